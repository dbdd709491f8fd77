"""``make demo-push``: how hard a push on the pelvis the walk on the ground survives.

``--config w1`` (the default) is the walk on the planarizer; ``--config w2`` the free 3-D
walk of the ankle-roll robot (``make demo-push-free``), where a lateral push is balance's
to take, so it is swept like the forward one.

The 20-step ground walk (as ``make demo-walk``: ten slaves, lockstep, all nodes in this
process), pushed once mid-walk at the pelvis's centre of mass by the sim (its ``push_*``
parameters): 0.1-s pushes of growing force, forward (+x) and lateral (+y), in each mode.
Survival is the walk's own criterion (:func:`lower_body_bringup.ground_truth.walk_metrics`):
the pelvis never below 80 % of its standing height, nothing but the soles on the ground,
and every step of the walk taken. Forward, the force grows in ``--force-step`` until a
push is not survived, then the limit is bisected ``--bisect`` times. Laterally the
planarizer's constraint holds the pelvis (y, roll and yaw are not coordinates of the
planarized robot), so the lateral pushes are taken by the boom: they are applied and the
walk is shown to go on, not a measure of balance.

Writes ``<out>/<timestamp>-push-<config>/`` with ``report.md`` (the sweep table) and, per mode,
``<mode>_push_velocity.png`` (the pelvis's forward velocity under each forward push) and
``<mode>_push_filmstrip.png`` (the walk under the largest forward push survived, side views
every 0.25 s).
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
from lower_body_bringup.filmstrip import walk_filmstrip
from lower_body_bringup.ground_truth import GroundTruthLog, WalkMetrics, walk_metrics
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.walk_configs import spec as walk_spec

#: The walk's figures start after the sim's settle onto the soles [s].
START_S = 0.1
#: Headings of the pushes [deg, world]: forward (+x) and to the robot's left (+y).
DIRECTIONS = {'forward': 0.0, 'lateral': 90.0}


@dataclass
class PushRun:
    """One pushed walk: the push, whether it was survived, and its ground truth."""

    direction: str
    force_n: float
    duration_s: float
    survived: bool
    why: str
    metrics: WalkMetrics
    log: GroundTruthLog
    wall_s: float

    @property
    def impulse_n_s(self) -> float:
        return self.force_n * self.duration_s


def pushed_walk(mode: str, force_n: float, direction_deg: float, args) -> tuple:
    """(log, master, wall time [s]) of the walk in ``mode`` with one push."""
    sim = {'push_start_s': [args.push_at], 'push_duration_s': [args.duration],
           'push_force_n': [float(force_n)], 'push_direction_deg': [float(direction_deg)]}
    spec = walk_spec(args.config, mode, args.steps, sim=sim)
    logs = {}
    t0 = time.monotonic()
    nodes = run_inprocess(spec, args.timeout, started=lambda _c, nodes: logs.setdefault(
        'log', GroundTruthLog.attach(nodes['lower_body_sim'])))
    return logs['log'], nodes['master'], time.monotonic() - t0


def survival(m: WalkMetrics, steps: int) -> tuple[bool, str]:
    """The walk's fall criterion, and every step taken (the closing one too)."""
    if m.fell:
        return False, m.fall_reason
    if m.steps < steps + 1:
        return False, f'{m.steps} of {steps + 1} steps'
    return True, ''


def run_one(mode: str, direction: str, force_n: float, args) -> PushRun:
    log, _master, wall = pushed_walk(mode, force_n, DIRECTIONS[direction], args)
    m = walk_metrics(log, START_S)
    ok, why = survival(m, args.steps)
    run = PushRun(direction, force_n, args.duration, ok, why, m, log, wall)
    print(f'demo-push: {mode} {direction} {force_n:.1f} N ({run.impulse_n_s:.2f} N·s): '
          f'{"survived" if ok else "not survived: " + why} ({wall:.0f} s wall)', flush=True)
    return run


def sweep(mode: str, direction: str, args) -> list[PushRun]:
    """Growing forces until one is not survived, then bisection of the limit."""
    step = args.lateral_step if direction == 'lateral' and args.lateral_step else args.force_step
    runs, force = [], step
    while force <= args.max_force:
        runs.append(run_one(mode, direction, force, args))
        if not runs[-1].survived:
            break
        force += step
    ok = [r.force_n for r in runs if r.survived]
    bad = [r.force_n for r in runs if not r.survived]
    lo, hi = (max(ok) if ok else 0.0), (min(bad) if bad else None)
    for _ in range(args.bisect if hi is not None else 0):
        mid = 0.5 * (lo + hi)
        runs.append(run_one(mode, direction, mid, args))
        lo, hi = (mid, hi) if runs[-1].survived else (lo, mid)
    return sorted(runs, key=lambda r: r.force_n)


def largest_survived(runs: list[PushRun]) -> PushRun | None:
    """The largest push survived below the smallest one not survived."""
    failed = [r.force_n for r in runs if not r.survived]
    limit = min(failed) if failed else np.inf
    ok = [r for r in runs if r.survived and r.force_n < limit]
    return max(ok, key=lambda r: r.force_n) if ok else None


def plot_velocity(mode: str, runs: list[PushRun], folder: Path, args) -> str:
    """The pelvis's forward velocity under each forward push, the push's window shaded."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 3.5))
    shown = [r for r in runs if r.direction == 'forward']
    colours = plt.cm.viridis(np.linspace(0, 0.9, max(len(shown), 1)))
    for r, colour in zip(shown, colours, strict=False):
        t = np.array(r.log.t_s)
        vx = np.gradient(np.array(r.log.pelvis)[:, 0], r.log.dt_s)
        ax.plot(t, vx, color=colour, lw=0.8, ls='-' if r.survived else ':',
                label=f'{r.impulse_n_s:.1f} N·s{"" if r.survived else " (fell)"}')
    ax.axvspan(args.push_at, args.push_at + args.duration, color='tab:red', alpha=0.2,
               label='push')
    ax.set_xlim(args.push_at - 1.0, args.push_at + 2.5)
    ax.set_ylim(-0.5, 1.5)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('pelvis dx/dt [m/s]')
    ax.set_title(f'{mode}: forward pushes of {args.duration} s at t = {args.push_at} s')
    ax.legend(loc='upper right', fontsize=7, ncol=3)
    fig.tight_layout()
    path = folder / f'{mode}_push_velocity.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def report(results: dict, figures: dict, folder: Path, args) -> str:
    """report.md: the sweep per mode and direction, the largest push survived."""
    planarized = args.config == 'w1'
    walk = ('the walk on the planarizer (`make demo-walk`\'s W1, ten slaves' if planarized
            else 'the free 3-D walk (`make demo-walk`\'s W2, the ankle-roll robot, twelve slaves')
    lines = [f'# Pushes on {walk.split(" (")[0]}', '',
             f'The {args.steps}-step ground walk: {walk}, lockstep), '
             f'pushed once at t = {args.push_at} s of sim time (a single support, mid-walk) '
             f'for {args.duration} s at the pelvis\'s centre of mass, in the world frame. '
             'Survived: the pelvis never below 80 % of its standing height, no link but the '
             f'soles on the ground, all {args.steps + 1} steps taken. Figures from the sim\'s '
             'ground truth.', '',
             '| mode | direction | largest push survived [N·s] | smallest not survived [N·s] |',
             '| --- | --- | --- | --- |']
    for mode, by_dir in results.items():
        for direction, runs in by_dir.items():
            best = largest_survived(runs)
            failed = [r.impulse_n_s for r in runs if not r.survived]
            note = ' (taken by the planarizer)' if direction == 'lateral' and planarized \
                else ''
            largest = f'{best.impulse_n_s:.2f}{note}' if best else 'none'
            smallest = f'{min(failed):.2f}' if failed else '-'
            lines.append(f'| {mode} | {direction} | {largest} | {smallest} |')
    lines += ['', '## The sweep', '',
              '| mode | direction | force [N] | impulse [N·s] | survived | steps | distance [m] '
              '| lowest pelvis / standing | max pitch [deg] | wall [s] |',
              '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for mode, by_dir in results.items():
        for direction, runs in by_dir.items():
            for r in runs:
                m = r.metrics
                lines.append(
                    f'| {mode} | {direction} | {r.force_n:.1f} | {r.impulse_n_s:.2f} | '
                    f'{"yes" if r.survived else "no: " + r.why} | {m.steps} | '
                    f'{m.distance_m:.3f} | {m.min_height_fraction:.3f} | '
                    f'{np.degrees(m.max_pitch_rad):.1f} | {r.wall_s:.0f} |')
    if planarized:
        lines += ['', 'Lateral pushes: on the planarizer y, roll and yaw are not coordinates '
                  'of the robot, so the boom takes a lateral push whole and the walk goes on; '
                  'the lateral figure that measures balance is the free 3-D walk\'s '
                  '(`make demo-push-free`).', '']
    for mode, names in figures.items():
        lines += [f'## {mode}', ''] + [f'![{n}]({n})' for n in names] + ['']
    text = '\n'.join(lines)
    (folder / 'report.md').write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    """``python -m lower_body_bringup.demo_push``."""
    p = argparse.ArgumentParser(prog='demo_push', description=__doc__.split('\n\n')[0])
    p.add_argument('--out', default='runs', help='parent folder of the run folder')
    p.add_argument('--config', choices=('w1', 'w2'), default='w1',
                   help='w1: the planarizer (ten slaves); w2: free 3-D (the ankle-roll robot)')
    p.add_argument('--modes', nargs='+', choices=('ppd', 'ctc'), default=['ppd', 'ctc'])
    p.add_argument('--steps', type=int, default=20)
    p.add_argument('--push-at', type=float, default=5.1, help='push start [s, sim time]')
    p.add_argument('--duration', type=float, default=0.1, help='push duration [s]')
    p.add_argument('--force-step', type=float, default=50.0, help='forward sweep step [N]')
    p.add_argument('--max-force', type=float, default=600.0, help='forward sweep end [N]')
    p.add_argument('--lateral-step', type=float, default=10.0,
                   help='w2: lateral sweep step [N]')
    p.add_argument('--directions', nargs='+', choices=tuple(DIRECTIONS),
                   default=list(DIRECTIONS), help='the pushes swept')
    p.add_argument('--bisect', type=int, default=2, help='bisections of each limit')
    p.add_argument('--lateral', type=float, nargs='*', default=[100.0, 400.0],
                   help='lateral forces [N] on the planarizer (w2 sweeps them as forward)')
    p.add_argument('--timeout', type=float, default=600.0, help='wall-time limit per run [s]')
    args = p.parse_args(argv)
    folder = Path(args.out) / f'{datetime.now():%Y-%m-%dT%H-%M-%S}-push-{args.config}'
    folder.mkdir(parents=True, exist_ok=True)
    results, figures = {}, {}
    for mode in args.modes:
        forward = sweep(mode, 'forward', args) if 'forward' in args.directions else []
        lateral = ([] if 'lateral' not in args.directions else sweep(mode, 'lateral', args)
                   if args.config == 'w2' else
                   [run_one(mode, 'lateral', f, args) for f in args.lateral])
        results[mode] = {'forward': forward, 'lateral': lateral}
        figures[mode] = [plot_velocity(mode, forward, folder, args)]
        best = largest_survived(forward)
        if best is not None:
            walk_filmstrip(best.log, folder / f'{mode}_push_filmstrip.png')
            figures[mode].append(f'{mode}_push_filmstrip.png')
    print(report(results, figures, folder, args))
    print(f'demo-push: run folder {folder.resolve()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
