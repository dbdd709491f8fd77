"""``make demo-walk``: the walk on the ground, once in ``ppd`` and once in ``ctc``, then its
report and figures; ``--config`` picks W1 (the planarizer, ten slaves; the default), W2 (the
``ankle_roll`` robot free in 3-D, twelve slaves) or the W2 turn
(:mod:`lower_body_bringup.walk_configs`), all lockstep. W2's report states each target
figure and whether it is met.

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
import dataclasses
import math
import sys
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
from lower_body_bringup.walk_configs import CONFIGS, run, spec, w2_checks
from lower_body_description.paths import urdf_text
from lower_body_msgs_py.joints import LEGS

#: The walk's figures start after the sim's settle onto the soles [s].
START_S = 0.1
#: The filmstrip's frames, every this long of sim time [s].
FILMSTRIP_PERIOD_S = 0.25


def run_mode(mode: str, args: argparse.Namespace,
             record: Path | None = None) -> tuple[GroundTruthLog, object, float]:
    """One walk in ``mode`` (``record``: into that MCAP file, with the state publisher):
    its ground truth, the master, the wall time [s]."""
    master = {'step_length_m': args.step_length, 'gait_period_s': args.gait_period,
              'touchdown_phase_reset': not args.no_phase_reset,
              **({'zmp_feedback_k_zmp': 0.0, 'zmp_feedback_k_com': 0.0}
                 if args.no_zmp_feedback else {})}
    stack = spec(args.config, mode, args.steps, master)
    if record is not None:  # a sim-time timeline (docs/tooling.md)
        extra = {**stack.extra, 'recorder': {'log_time_from_clock': True},
                 'state_publisher': {'publish_frequency': 50.0,
                                     'robot_description': urdf_text(stack.robot)}}
        stack = dataclasses.replace(stack, record=str(record), tf=True, extra=extra)
    return run(stack, args.timeout)


def plot(mode: str, log: GroundTruthLog, m: WalkMetrics, folder: Path) -> list[str]:
    """The four figures of one walk; their file names."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = np.array(log.t_s)
    pelvis = np.array(log.pelvis)
    names = []

    extent = np.ptp(pelvis[:, :2], axis=0) + 0.4
    tall = extent[1] / extent[0] > 0.25  # a turn: a taller figure at the same aspect
    fig, ax = plt.subplots(figsize=(11, min(9.0, 11 * extent[1] / extent[0] + 2) if tall else 3))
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
    if tall:  # a turn leaves the upper left corner empty
        ax.legend(loc='upper left', fontsize=8)
    else:
        ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.55), ncol=3, fontsize=8)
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


TITLES = {'w1': 'W1 (planarizer, ten slaves, lockstep)',
          'w2': 'W2 (the ankle_roll robot free in 3-D, twelve slaves, lockstep)',
          'w2-turn': 'the W2 turn (free in 3-D, twelve slaves, lockstep; 45° over six steps '
                     'from step 5 by the hip yaws)'}


def report(results: dict, folder: Path, args: argparse.Namespace) -> str:
    """report.md of the walks."""
    slaves = 'ten' if args.config == 'w1' else 'twelve'
    lines = [f'# Walking on the ground: {TITLES[args.config]}', '',
             f'{args.steps} steps of {args.step_length} m and a closing step, gait period '
             f'{args.gait_period} s (0.4 s per step); phase reset at touchdown '
             f'{"off" if args.no_phase_reset else "on"}, CoM-ZMP feedback '
             f'{"off" if args.no_zmp_feedback else "on"}. The sim, the master and the '
             f'{slaves} slaves run in this process (`lower_body_bringup.inprocess`), each '
             'node as in its own. The robot stands for the first 1.4 s (the pattern\'s start '
             'hold and shift) before its first step, which the whole run\'s speed counts. '
             f'Figures from the sim\'s ground truth after t = {START_S} s (no controller '
             'reads it).', '',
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
        ('max pelvis roll [deg]', lambda m, r: f'{math.degrees(m.max_roll_rad):.2f}'),
        ('final heading [deg]', lambda m, r: f'{math.degrees(r[0].yaw[-1]):.1f}'),
        ('path length [m]', lambda m, r: f'{m.path_m:.3f}'),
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
    if args.config != 'w1':
        lines += ['', '**The targets** (W2: the stack\'s nodes, one per joint, in this process, '
                  'lockstep; the same run bit for bit as through the launcher\'s processes).', '',
                  '| figure | target | ' + ' | '.join(results) + ' |',
                  '| --- | --- |' + ' --- |' * len(results)]
        checks = {mode: w2_checks(r[3], r[0], r[1].planner.task, args.steps)
                  for mode, r in results.items()}
        for i, first in enumerate(next(iter(checks.values()))):
            cells = [f'{c[i].value} ({"met" if c[i].met else "NOT met"})'
                     for c in checks.values()]
            lines.append(f'| {first.figure} | {first.target} | ' + ' | '.join(cells) + ' |')
        met = all(c.met for cs in checks.values() for c in cs)
        lines += ['', f'Every target met: {"yes" if met else "no"}.']
    lines += ['', '**What the figures mean.**', '',
              '- *ZMP margin*: the distance of the ZMP of the measured foot wrenches inside the '
              'support polygon (the loaded soles\' outline); negative is outside. "Along x" '
              'counts the sagittal extent only. On the planarizer (W1), which holds the '
              'pelvis\'s roll, the walk has no lateral sway, so the stance sole bears on its '
              'inner edge and the 2-D margin sits near 0 while the margin along x is the '
              'walk\'s.',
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
    p.add_argument('--config', choices=CONFIGS, default='w1',
                   help='w1: the planarizer; w2: free in 3-D (ankle_roll robot); w2-turn: '
                        'w2 with the sudden turn')
    p.add_argument('--modes', nargs='+', choices=('ppd', 'ctc'), default=['ppd', 'ctc'])
    p.add_argument('--steps', type=int, default=20)
    p.add_argument('--step-length', type=float, default=0.1)
    p.add_argument('--gait-period', type=float, default=0.8)
    p.add_argument('--no-phase-reset', action='store_true')
    p.add_argument('--no-zmp-feedback', action='store_true')
    p.add_argument('--no-record', action='store_true', help='no MCAP recording')
    p.add_argument('--timeout', type=float, default=600.0, help='wall-time limit per run [s]')
    args = p.parse_args(argv)
    name = 'ground-walk' if args.config == 'w1' else f'ground-{args.config}'
    folder = Path(args.out) / f'{datetime.now():%Y-%m-%dT%H-%M-%S}-{name}'
    folder.mkdir(parents=True, exist_ok=True)
    results = {}
    for mode in args.modes:
        slaves = 'ten' if args.config == 'w1' else 'twelve'
        print(f'demo: {args.config} {mode}: sim, master and {slaves} slaves in this process',
              flush=True)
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
