"""``make demo-gear-ratio``: does a larger gear ratio shrink the coupling error as the model
says (Eq. 17–19: the coupling d reaches the motor as d/η against an inertia that grows
like η²)?

The paper's 5-s experiment (ppd, no feed-forward, right leg, lockstep) through the
distributed stack, one process per node as ``lower_body_launch`` starts it, recorded to
MCAP, with every joint's gear ratio η scaled by 0.25, 0.5, 1 and 2. The motor (I_a, B_a,
K_T, K_b, R_a) stays; the driver's current limit is scaled by 1/scale, so the peak link
torque η K_T i_max is the same in every run; the supply stays 48 V, so the back-EMF
K_b η θ̇ grows with η against it. Each run's records are a scaled copy of the description
in the run folder, given to every process of the stack by ``LOWER_BODY_DESCRIPTION_DIR``;
the slaves design their gains from them (ω_n = 0.5 ω_res, ζ = 1, Eq. 33–37). On the rigid sim (the
model's assumption) and on the flexible one. Writes ``<out>/<timestamp>-gear-ratio/`` with
``report.md``, ``gear_ratio.png`` and per run ``recording.mcap``, ``series.npz`` (the series
read from the recording) and the scaled ``description/``. Two runs at once
(:func:`.flex_study.run_cases`).

The model (``lower_body_control.gear_study``, also the analysis command's): along the
trajectory d = τ_RNEA − M_ii q̈ (Eq. 16–17), the actuator torque
τ_a = (I_a + M_ii/η²) η q̈ + (B_a + B/η²) η q̇ + d/η (Eq. 18–19), current τ_a/K_T, voltage
K_b η q̇ + R_a i; the error the coupling causes on the servo's unit-inertia loop is at most
max|d| / ((η² I_a + M_max) K_p(η)).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shutil
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import yaml
from lower_body_bringup import flex_study as fs
from lower_body_control.gear_study import CouplingProfile, coupling_profile, gear_study
from lower_body_control.trajectory import paper_experiment
from lower_body_description.actuators import ActuatorParams, load_actuators
from lower_body_description.paths import actuators_path, urdf_path
from lower_body_msgs_py.joints import leg_joints

SCALES = (0.25, 0.5, 1.0, 2.0)


# --- scaled descriptions ---------------------------------------------------------------------

def scaled_record(record: ActuatorParams, scale: float) -> ActuatorParams:
    """η × scale, the current limit / scale (η K_T i_max kept), the motor unchanged."""
    return dataclasses.replace(record, gear_ratio=record.gear_ratio * scale,
                               current_limit_a=record.current_limit_a / scale)


def write_description(folder: Path, scale: float) -> Path:
    """A description directory (``urdf/``, ``config/actuators.yaml``) with every record
    scaled (:func:`scaled_record`); the URDF is the current one (its effort limits, the
    peak torques, do not change)."""
    (folder / 'urdf').mkdir(parents=True, exist_ok=True)
    (folder / 'config').mkdir(parents=True, exist_ok=True)
    shutil.copyfile(urdf_path(), folder / 'urdf' / urdf_path().name)
    records = load_actuators()
    entries = {}
    for j, r in records.items():
        d = dataclasses.asdict(scaled_record(r, scale))
        d.pop('joint')
        entries[j] = d
    header = (f'# {actuators_path()} with every gear ratio x {scale:g} and every current '
              f'limit / {scale:g} (demo_gear_ratio.scaled_record)\n')
    (folder / 'config' / 'actuators.yaml').write_text(
        header + yaml.safe_dump({'actuators': entries}, sort_keys=False), encoding='utf-8')
    load_actuators(folder / 'config' / 'actuators.yaml')  # validates
    return folder


# --- the model -------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Prediction:
    """The model's figures of one joint at gear ratio ``eta`` (SI)."""

    eta: float
    error_bound_rad: float
    current_a: float
    voltage_v: float
    kp: float


def coupling(joints, samples: int = 501) -> dict[str, CouplingProfile]:
    """Per joint: its motion, M_ii and the coupling d along the paper experiment (Pinocchio,
    no armature; the joints not in ``joints`` at 0)."""
    from lower_body_description.robot_model import build_pinocchio_model

    model, data = build_pinocchio_model()
    traj = paper_experiment(joints=joints)
    return {j: coupling_profile(model, data, traj, j, samples) for j in traj.joint_names}


def predict(record: ActuatorParams, prof: CouplingProfile, eta: float) -> Prediction:
    """Eq. 18–19 at gear ratio ``eta`` with ``record``'s motor (the gear study at one η)."""
    study = gear_study(record, prof, np.array([float(eta)]))
    return Prediction(float(eta), float(study.error_bound_rad[0]), float(study.current_a[0]),
                      float(study.voltage_v[0]), float(study.kp_allowed[0]))


def slope(x, y) -> float:
    """The least-squares slope of log y against log x."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


# --- the demo --------------------------------------------------------------------------------

def scale_case(out: Path, scale: float, links: str) -> fs.Case:
    """The run at η × ``scale`` on the ``links`` robot, its records written now."""
    desc = write_description(out / f'description-x{scale:g}', scale)
    return fs.Case(f'{links}-x{scale:g}', out / f'{links}-x{scale:g}',
                   {'links': links, 'description': desc})


def plot(results: dict, predictions: dict, joints, records, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 5))
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    scales = sorted(next(iter(results.values())))
    for k, j in enumerate(joints):
        c = colors[k % len(colors)]
        etas = [records[j].gear_ratio * s for s in scales]
        pred = predictions[j]
        for links, style in (('rigid', '-o'), ('flexible', ':s')):
            if links not in results:
                continue
            figs = [results[links][s][1][k] for s in scales]
            axes[0].loglog(etas, [f.rms_link_error_rad for f in figs], style, color=c, ms=4,
                           label=f'{j} ({links})')
            axes[1].plot(etas, [f.peak_current_a for f in figs], style, color=c, ms=4)
            axes[2].plot(etas, [f.peak_voltage_v for f in figs], style, color=c, ms=4)
        axes[0].loglog(etas, [p.error_bound_rad for p in pred], '--', color=c, lw=1)
        axes[1].plot(etas, [p.current_a for p in pred], '--', color=c, lw=1)
        axes[2].plot(etas, [p.voltage_v for p in pred], '--', color=c, lw=1)
    axes[2].axhline(records[joints[0]].voltage_limit_v, color='r', lw=1)
    axes[0].set_ylabel('RMS link error over the motion [rad] (dashed: model bound)')
    axes[1].set_ylabel('peak current [A] (dashed: model)')
    axes[2].set_ylabel('peak voltage [V] (dashed: model; red: supply)')
    ticks = sorted({records[j].gear_ratio * s for j in joints for s in scales})
    for ax in axes:
        ax.set_xlabel('gear ratio η')
        ax.set_xscale('log')
        ax.set_xticks(ticks, [f'{t:g}' for t in ticks], fontsize=7, rotation=60)
        ax.minorticks_off()
        ax.grid(True, which='both', alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.suptitle('Paper experiment, PPD without feed-forward, gains re-designed per η')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(out: Path, results: dict, predictions: dict, joints, records,
                 timing: list[str]) -> Path:
    scales = sorted(next(iter(results.values())))
    lines = ['# Gear-ratio study (Eq. 14–24, 17–19)', '',
             'The paper argues that a proper gear ratio makes the coupling torques that the PPD '
             'servo ignores negligible: d reaches the motor as d/η (Eq. 19) while the motor-'
             'side inertia I_a + M/η² (Eq. 20) tends to I_a, so the error falls like 1/η² at '
             'the servo\'s own gains. Here every joint\'s η is scaled by '
             + ', '.join(f'{s:g}' for s in scales) + '. The motor stays (I_a, B_a, K_T, K_b, '
             'R_a); the driver\'s current limit is divided by the scale so the peak link torque '
             'η K_T i_max stays reachable; the supply stays 48 V. The slaves design their '
             'gains from the scaled records (ω_n = 0.5 ω_res, ζ = 1, Eq. 33–37; ω_res = '
             'ω_o √(I_o/I_max) changes with η). PPD, no feed-forward. Every run is the '
             'distributed stack, one process per node, as `lower_body_launch` starts it; '
             'the figures are computed from its recording (the flexible sim\'s link side '
             'from `/lower_body/link_states`; the rigid sim publishes the encoder only, so '
             'there the link angle is its quantised reading).', '',
             'Model (the gear study): error ≤ max|d| / ((η² I_a + M_max) K_p(η)); current '
             'and voltage from τ_a = (I_a + M_ii/η²) η q̈ + (B_a + B/η²) η q̇ + d/η.', '']
    for links in results:
        lines += [f'## {links.capitalize()} robot', '',
                  '| joint | η | ω_n [rad/s] | RMS link error [rad] | model bound [rad] | '
                  'peak current [A] | model [A] | current limit [A] | peak voltage [V] | '
                  'model [V] | time at a limit | stable at rest |', '|' + ' --- |' * 12]
        for k, j in enumerate(joints):
            for n, s in enumerate(scales):
                f = results[links][s][1][k]
                p = predictions[j][n]
                lines.append(
                    f'| {j} | {p.eta:g} | {math.sqrt(p.kp):.1f} | {f.rms_link_error_rad:.2e} '
                    f'| {p.error_bound_rad:.2e} | {f.peak_current_a:.2f} | {p.current_a:.2f} '
                    f'| {records[j].current_limit_a / s:.1f} | {f.peak_voltage_v:.1f} '
                    f'| {p.voltage_v:.1f} | {100 * f.saturated_fraction:.0f} % '
                    f'| {"yes" if f.stable else "no"} |')
        lines += ['', '| joint | measured slope d log(RMS error) / d log η | model slope | '
                  'measured slope, η ≥ design | model, η ≥ design |',
                  '| --- | --- | --- | --- | --- |']
        for k, j in enumerate(joints):
            etas = [p.eta for p in predictions[j]]
            meas = [results[links][s][1][k].rms_link_error_rad for s in scales]
            model = [p.error_bound_rad for p in predictions[j]]
            hi = [n for n, s in enumerate(scales) if s >= 1.0]
            lines.append(f'| {j} | {slope(etas, meas):.2f} | {slope(etas, model):.2f} | '
                         f'{slope([etas[n] for n in hi], [meas[n] for n in hi]):.2f} | '
                         f'{slope([etas[n] for n in hi], [model[n] for n in hi]):.2f} |')
        lines.append('')
    if 'rigid' in results:
        agree = []
        for k, j in enumerate(joints):
            etas = [p.eta for p in predictions[j]]
            meas = [results['rigid'][s][1][k].rms_link_error_rad for s in scales]
            model = [p.error_bound_rad for p in predictions[j]]
            hi = [n for n, s in enumerate(scales) if s >= 1.0]
            agree.append((j, slope(etas, meas), slope(etas, model),
                          slope([etas[n] for n in hi], [meas[n] for n in hi]),
                          slope([etas[n] for n in hi], [model[n] for n in hi])))
        close = [j for j, m, p, _, _ in agree if abs(m - p) <= 0.3]
        close_hi = [j for j, _, _, m, p in agree if abs(m - p) <= 0.3]
        limited = [f'{j} at η = {records[j].gear_ratio * s:g} '
                   f'({100 * results["rigid"][s][1][k].saturated_fraction:.0f} % of the time)'
                   for k, j in enumerate(joints) for s in scales
                   if results['rigid'][s][1][k].saturated_fraction > 0]
        lines += ['## Finding', '',
                  f'On the rigid robot the measured slope is the model\'s within 0.3 for '
                  f'{", ".join(close) or "no joint"}'
                  + ('; not for ' + ', '.join(f'{j} ({m:.2f} against {p:.2f})'
                                              for j, m, p, _, _ in agree if j not in close)
                     if len(close) < len(agree) else '')
                  + f'. From the design η up it is for {", ".join(close_hi) or "no joint"}. '
                  + ('At a limit of the driver during the motion: ' + ', '.join(limited) + '. '
                     if limited else '')
                  + 'The model bound lies above '
                  'the measured error where the coupling sets it (it takes max|d| as a '
                  'constant disturbance). The model\'s d = τ − M_ii(q) q̈ leaves out the '
                  'servo\'s other approximation, a constant link inertia (the nominal M_ii, '
                  'Eq. 20, 25–27): where M_ii(q) is far above it the loop is '
                  '(η² I_a + M_ii)/(η² I_a + M_nom) times softer than designed, a factor '
                  'that tends to 1 as η grows and steepens the measured slope. The hip yaw\'s '
                  'inertia varies 65× (0.009–0.60 kg·m²): 34× softer at η = 25, 5× at '
                  '100; its designed ω_n also falls with η (ω_res = ω_o √(I_o/I_max)).', '']
    lines += ['## Plot', '', '- `gear_ratio.png`: RMS link error against η on log-log axes '
              'beside the model bound; the peak current and voltage against η beside the '
              'model\'s and the supply.', '', '## Timing', '']
    lines += ['- every run: the launcher, one process per node (sim, master, five slaves, '
              'recorder), process start-up included', *timing]
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m lower_body_bringup.demo_gear_ratio`` (``make demo-gear-ratio``)."""
    p = argparse.ArgumentParser(prog='demo_gear_ratio', description=__doc__.split('\n\n')[0])
    p.add_argument('--out', default='runs', help='parent folder of the run folder')
    p.add_argument('--scales', type=float, nargs='+', default=list(SCALES))
    p.add_argument('--links', nargs='+', choices=('rigid', 'flexible'),
                   default=['rigid', 'flexible'])
    p.add_argument('--workers', type=int, default=fs.WORKERS,
                   help='runs at once, each stack on its own ROS domain (1: one after the '
                        'other on ROS_DOMAIN_ID)')
    args = p.parse_args(argv)
    t_all, load_at_start = time.monotonic(), os.getloadavg()
    out = Path(args.out) / f'{datetime.now():%Y%m%dT%H%M%S}-gear-ratio'
    out.mkdir(parents=True, exist_ok=True)
    joints = leg_joints('right')
    records = load_actuators(joints=list(joints))
    scales = sorted(args.scales)
    prof = coupling(joints)
    predictions = {j: [predict(records[j], prof[j], records[j].gear_ratio * s)
                       for s in scales] for j in joints}
    keys = [(links, s) for links in args.links for s in scales]
    cases = [scale_case(out, s, links) for links, s in keys]
    t0 = time.monotonic()
    runs = fs.run_cases(cases, args.workers, log=lambda line: print(
        f'demo-gear-ratio: {line}', flush=True))
    walls = {f'{len(cases)} runs': time.monotonic() - t0}
    results: dict = {links: {} for links in args.links}
    for (links, s), run in zip(keys, runs, strict=True):
        results[links][s] = (run, fs.run_figures(run))
    plot(results, predictions, joints, records, out / 'gear_ratio.png')
    walls['total'] = time.monotonic() - t_all
    timing = fs.timing_lines(walls, runs, args.workers, load_at_start, os.getloadavg())
    report = write_report(out, results, predictions, joints, records, timing)
    print(report.read_text(encoding='utf-8'))
    print(f'demo-gear-ratio: run folder {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
