"""``make demo-walk``: the walk on the ground (configuration W1: the planarizer, ten slaves,
lockstep), once in ``ppd`` and once in ``ctc``, then its report and figures.

All nodes run in this process (:func:`lower_body_bringup.inprocess.run_inprocess`): the
figures are the sim's ground truth, read from its physics
(:class:`lower_body_bringup.ground_truth.GroundTruthLog`), which no controller reads.

Writes ``<out>/<timestamp>-ground-walk/`` with ``report.md`` and, per mode,
``<mode>_top_view.png`` (pelvis path and footprints), ``<mode>_zmp.png`` (the measured ZMP
against the support polygon along x), ``<mode>_contacts.png`` (each foot's vertical force,
the landings), ``<mode>_pelvis.png`` (pelvis height and pitch) and ``<mode>_filmstrip.png``
(side views of the robot every 0.25 s, rendered by pybullet without a display), and
``<mode>/recording.mcap``: every topic of the run, with ``/robot_description`` and the robot's
frames on ``/tf`` (world → pelvis, the links below it), which Foxglove's 3D panel shows
walking in the world (docs/tooling.md; ``--no-record``: none).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np
from lower_body_bringup.filmstrip import walk_filmstrip
from lower_body_bringup.ground_truth import (
    GroundTruthLog,
    WalkMetrics,
    measured_zmp_world,
    walk_metrics,
)
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py.joints import LEGS

#: The walk's figures start after the sim's settle onto the soles [s].
START_S = 0.1
#: The filmstrip's frames, every this long of sim time [s].
FILMSTRIP_PERIOD_S = 0.25


def run_mode(mode: str, args: argparse.Namespace,
             record: Path | None = None) -> tuple[GroundTruthLog, object, float]:
    """One walk in ``mode`` (``record``: into that MCAP file, with the state publisher):
    its ground truth, the master, the wall time [s]."""
    lease = {'liveliness_lease_s': 1.0}
    master = {'walk_steps': args.steps, 'step_length_m': args.step_length,
              'gait_period_s': args.gait_period,
              'touchdown_phase_reset': not args.no_phase_reset, **lease,
              **({'zmp_feedback_k_zmp': 0.0, 'zmp_feedback_k_com': 0.0}
                 if args.no_zmp_feedback else {})}
    spec = StackSpec(legs='both', mode=mode, task='ground_walk', base='planarized',
                     record=str(record) if record else None, tf=record is not None,
                     extra={'master': master, 'slave': lease, 'sim': lease,
                            'state_publisher': {'publish_frequency': 50.0},
                            'recorder': {'log_time_from_clock': True}})  # a sim-time timeline
    logs = {}
    t0 = time.monotonic()
    nodes = run_inprocess(spec, args.timeout, started=lambda _c, nodes: logs.setdefault(
        'log', GroundTruthLog.attach(nodes['lower_body_sim'])))
    return logs['log'], nodes['master'], time.monotonic() - t0


def plot(mode: str, log: GroundTruthLog, m: WalkMetrics, folder: Path) -> list[str]:
    """The four figures of one walk; their file names."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = np.array(log.t_s)
    pelvis = np.array(log.pelvis)
    names = []

    fig, ax = plt.subplots(figsize=(11, 3))
    ax.plot(pelvis[:, 0], pelvis[:, 1], 'k-', label='pelvis')
    for side, colour in zip(LEGS, ('tab:red', 'tab:blue'), strict=True):
        for k in [int(np.searchsorted(t, x)) for x in m.touchdowns_s[side]]:
            k = min(k + 50, len(t) - 1)  # settled on the ground
            corners = np.array(log.corners[side][k])[[0, 1, 3, 2, 0], :2]
            ax.plot(corners[:, 0], corners[:, 1], color=colour, lw=1)
        ax.plot([], [], color=colour, label=f'{side} footprints')
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(f'{mode}: top view, {m.steps} steps, {m.distance_m:.2f} m')
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.55), ncol=3, fontsize=8)  # below
    names.append(_save(fig, folder / f'{mode}_top_view.png'))

    zmp_x, lo, hi, tz = [], [], [], []
    for k in range(0, len(t), 2):
        zmp, loaded = measured_zmp_world(log, k)
        if zmp is None:
            continue
        xs = [c[0] for side in loaded for c in log.corners[side][k]]
        tz.append(t[k])
        zmp_x.append(zmp[0])
        lo.append(min(xs))
        hi.append(max(xs))
    fig, ax = plt.subplots(figsize=(11, 3.5))
    ax.fill_between(tz, lo, hi, color='0.85', label='support polygon (x extent)')
    ax.plot(tz, zmp_x, 'k-', lw=0.8, label='ZMP of the measured wrenches')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('x [m]')
    ax.set_title(f'{mode}: ZMP vs support polygon; smallest margin along x '
                 f'{m.zmp_margin_x_m * 1e3:.1f} mm')
    ax.legend(loc='upper left', fontsize=8)
    names.append(_save(fig, folder / f'{mode}_zmp.png'))

    fig, ax = plt.subplots(figsize=(11, 3))
    for side, colour in zip(LEGS, ('tab:red', 'tab:blue'), strict=True):
        ax.plot(t, np.array(log.force[side])[:, 2], color=colour, lw=0.8, label=side)
        for x in m.touchdowns_s[side]:
            ax.axvline(x, color=colour, lw=0.5, ls=':')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('f_z [N]')
    ax.set_title(f'{mode}: contact timeline (landings dotted)')
    ax.legend(loc='upper right', fontsize=8)
    names.append(_save(fig, folder / f'{mode}_contacts.png'))

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 4.5), sharex=True)
    a1.plot(t, pelvis[:, 2], 'k-')
    a1.axhline(0.8 * log.standing_height_m, color='tab:red', ls='--', lw=0.8,
               label='fall: 80 % of standing')
    a1.set_ylabel('pelvis z [m]')
    a1.legend(loc='lower right', fontsize=8)
    a2.plot(t, np.degrees(log.pitch), 'k-')
    a2.set_ylabel('pitch [deg]')
    a2.set_xlabel('t [s]')
    a1.set_title(f'{mode}: pelvis height and pitch')
    names.append(_save(fig, folder / f'{mode}_pelvis.png'))
    walk_filmstrip(log, folder / f'{mode}_filmstrip.png', FILMSTRIP_PERIOD_S)
    names.append(f'{mode}_filmstrip.png')
    return names


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path.name


def report(results: dict, folder: Path, args: argparse.Namespace) -> str:
    """report.md of the walks."""
    lines = ['# Walking on the ground: W1 (planarizer, ten slaves, lockstep)', '',
             f'{args.steps} steps of {args.step_length} m and a closing step, gait period '
             f'{args.gait_period} s (0.4 s per step); phase reset at touchdown '
             f'{"off" if args.no_phase_reset else "on"}, CoM-ZMP feedback '
             f'{"off" if args.no_zmp_feedback else "on"}. The sim, the master and the ten '
             'slaves run in this process (`lower_body_bringup.inprocess`), each node as in its '
             'own. The robot stands for the first 1.4 s (the pattern\'s start hold and shift) '
             'before its first step, which the whole run\'s speed counts. Figures from the '
             f'sim\'s ground truth after t = {START_S} s (no controller reads it).', '',
             '| figure | ' + ' | '.join(results) + ' |', '| --- |' + ' --- |' * len(results)]
    rows = [
        ('steps (landings)', lambda m, r: f'{m.steps}'),
        ('fell', lambda m, r: 'no' if not m.fell else m.fall_reason),
        ('distance [m]', lambda m, r: f'{m.distance_m:.3f}'),
        ('speed, first to last landing [m/s]', lambda m, r: f'{m.step_speed_m_s:.3f}'),
        ('speed, whole run [m/s]', lambda m, r: f'{m.speed_m_s:.3f}'),
        ('max slip per stance [mm]', lambda m, r: f'{m.max_slip_m * 1e3:.2f}'),
        ('smallest ZMP margin, 2-D [mm]', lambda m, r: f'{m.zmp_margin_m * 1e3:.2f}'),
        ('smallest ZMP margin along x [mm]', lambda m, r: f'{m.zmp_margin_x_m * 1e3:.2f}'),
        ('median ZMP margin, 2-D [mm]',
         lambda m, r: f'{np.median(m.zmp_margins_m) * 1e3:.2f}'),
        ('ZMP margin along x: 1st / 5th percentile, median [mm]',
         lambda m, r: ' / '.join(f'{v * 1e3:.1f}' for v in
                                 np.percentile(m.zmp_margins_x_m, [1, 5, 50]))),
        ('lowest pelvis / standing', lambda m, r: f'{m.min_height_fraction:.3f}'),
        ('max pelvis pitch [deg]', lambda m, r: f'{math.degrees(m.max_pitch_rad):.2f}'),
        ('scuffs and bounces', lambda m, r: f'{m.scuffs}'),
        ('phase resets; final clock shift [ms]',
         lambda m, r: '-' if r[1].ground.phase_reset is None else
         f'{len(r[1].ground.phase_reset.events)}; {r[1].planner.task.delay(1e9)[0] * 1e3:.1f}'),
        ('ticks with late sensor readings', lambda m, r: f'{r[1].ground.sensors.late}'),
        ('wall time [s]', lambda m, r: f'{r[2]:.1f}'),
    ]
    for name, cell in rows:
        cells = (cell(r[3], r) for r in results.values())
        lines.append(f'| {name} | ' + ' | '.join(_no_negative_zero(c) for c in cells) + ' |')
    lines += ['', '**What the figures mean.**', '',
              '- *ZMP margin*: the distance of the ZMP of the measured foot wrenches inside the '
              'support polygon (the loaded soles\' outline); negative is outside. "Along x" '
              'counts the sagittal extent only. On the planarizer, which holds the pelvis\'s '
              'roll, the walk has no lateral sway, so the stance sole bears on its inner edge '
              'and the 2-D margin sits near 0 while the margin along x is the walk\'s.',
              '- *lowest pelvis / standing*: the lowest pelvis height over the standing '
              'height, a ratio; a fall is below 0.8 (or any link but a sole on the ground).',
              '- *scuffs and bounces*: touchdowns of a swing sole that are not landings (a '
              'toe brushing the ground in flight, a heel bouncing once after a landing).',
              '- *final clock shift*: how far the phase reset moved the pattern\'s clock by '
              'the end; positive is a delay (the feet landed late), negative an advance.',
              '- *ticks with late sensor readings*: master ticks whose IMU or wrench reading '
              'of one task period before was not there (docs/walking.md).',
              f'- *filmstrip*: the robot seen from its right every {FILMSTRIP_PERIOD_S} s of '
              'sim time (left to right, then down), the camera following the pelvis; ground '
              'marks every 0.25 m.', '']
    for mode, r in results.items():
        lines += [f'## {mode}', ''] + [f'![{n}]({n})' for n in r[4]] + ['']
    text = '\n'.join(lines)
    (folder / 'report.md').write_text(text)
    return text


def _no_negative_zero(cell: str) -> str:
    """'-0.00' as '0.00' (a margin rounded to zero from below)."""
    return ' / '.join(v[1:] if v.startswith('-0') and not v.strip('-0.') else v
                      for v in cell.split(' / '))


def main(argv: list[str] | None = None) -> int:
    """``python -m lower_body_bringup.demo_ground_walk``."""
    p = argparse.ArgumentParser(prog='demo_ground_walk', description=__doc__.split('\n\n')[0])
    p.add_argument('--out', default='runs', help='parent folder of the run folder')
    p.add_argument('--modes', nargs='+', choices=('ppd', 'ctc'), default=['ppd', 'ctc'])
    p.add_argument('--steps', type=int, default=20)
    p.add_argument('--step-length', type=float, default=0.1)
    p.add_argument('--gait-period', type=float, default=0.8)
    p.add_argument('--no-phase-reset', action='store_true')
    p.add_argument('--no-zmp-feedback', action='store_true')
    p.add_argument('--no-record', action='store_true', help='no MCAP recording')
    p.add_argument('--timeout', type=float, default=600.0, help='wall-time limit per run [s]')
    args = p.parse_args(argv)
    folder = Path(args.out) / f'{datetime.now():%Y-%m-%dT%H-%M-%S}-ground-walk'
    folder.mkdir(parents=True, exist_ok=True)
    results = {}
    for mode in args.modes:
        print(f'demo: {mode}: sim, master and ten slaves in this process', flush=True)
        log, master, wall = run_mode(
            mode, args, None if args.no_record else folder / mode / 'recording.mcap')
        m = walk_metrics(log, START_S)
        results[mode] = (log, master, wall, m, plot(mode, log, m, folder))
        print(f'demo: {mode}: {m.steps} steps, {m.distance_m:.2f} m in {wall:.1f} s wall',
              flush=True)
    print(report(results, folder, args))
    print(f'demo: run folder {folder.resolve()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
