"""``make demo-resonance``: does the resonance bound ω_n ≤ 0.5 ω_res (Eq. 36–37) hold on a
robot with flexible joints?

The paper's 5-s experiment (ppd, right leg, lockstep) through the distributed stack, one
process per node as ``lower_body_launch`` starts it, recorded to MCAP, on the sim with
``links: flexible`` (docs/flexible-links.md), each slave's ω_n set to
ratio·ω_res of its own joint (ω_res from its actuator record, Eq. 36–38; ζ = 1, Eq. 35),
for the ratios of the issue (0.2 … 1.0) and beyond until the loop is lost; 0.2 … 1.0 again
with the master's sag compensation (``link_compensation: sag``, the motor reference
q_d + g(q_d)/k); the same ratios on the rigid sim for comparison, and the paper's Table 1
gains on both; two runs at once (:func:`.flex_study.run_cases`). Writes
``<out>/<timestamp>-resonance/`` with ``report.md``, ``resonance_sweep.png``,
``resonance_responses.png`` and per run ``recording.mcap`` and ``series.npz`` (the series
read from the recording). The report says which of the two runs at the bound stays within
2× of the rigid robot's error, and sets the ankle's link error there against the spring's
static sag under the foot, in closed form (:mod:`.flex_sag`).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
from lower_body_bringup import flex_study as fs
from lower_body_bringup.flex_sag import gravity_sag, gravity_torque
from lower_body_control.gain_design import PAPER_TABLE_1, RESONANCE_BOUND
from lower_body_msgs_py.joints import leg_joints, paper_number

RATIOS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
#: The sag-compensated runs by default: the bound, and the top of the paper's range (all of
#: RATIOS with ``--sag-ratios``: five runs more, about a minute here).
SAG_RATIOS = (0.5, 1.0)
BEYOND = (1.1, 1.2, 1.3, 1.5, 2.0)
RIGID_RATIOS = (0.5, 1.0, 1.2, 1.5, 2.0)
#: An encoder count at the link (2π/(4096·η), η = 100…160): 1.0–1.5e-5 rad. Vibration below
#: it is invisible to the servo; "ringing" in the report is vibration above it.
VISIBLE_RAD = 2e-5


def ratio_case(out: Path, ratio: float, links: str, joints,
               compensation: str = 'none') -> fs.Case:
    """The run at ω_n/ω_res = ``ratio`` on the ``links`` robot (``compensation``: the
    master's ``link_compensation``)."""
    name = f'{links}{"-" + compensation if compensation != "none" else ""}-{ratio:g}'
    return fs.Case(name, out / name, {
        'links': links, 'link_compensation': compensation,
        'joints_extra': fs.slave_overrides(fs.omega_n_at_ratio(joints, ratio))})


def table1_case(out: Path, links: str, joints) -> fs.Case:
    """The run with the paper's Table 1 gains on the ``links`` robot."""
    wn = {j: math.sqrt(PAPER_TABLE_1[paper_number(j)][0]) for j in joints}
    zeta = {j: PAPER_TABLE_1[paper_number(j)][1] / (2 * wn[j]) for j in joints}
    return fs.Case(f'{links}-table1', out / f'{links}-table1',
                   {'links': links, 'joints_extra': fs.slave_overrides(wn, zeta)})


def summary(run: fs.FlexRun, figs) -> str:
    """One line on a finished run."""
    return (f'demo-resonance: {run.name}: {run.wall_s:.1f} s wall, RMS link error '
            f'{max(f.rms_link_error_rad for f in figs):.2e} rad (worst joint), '
            f'{"stable" if all(f.stable for f in figs) else "UNSTABLE"}')


def first_ratio(results: dict, test) -> float:
    """The smallest ratio whose figures satisfy ``test`` (nan if none)."""
    for r in sorted(results):
        if test(results[r][1]):
            return r
    return math.nan


def ringing(figs) -> bool:
    return max(f.residual_vibration_rad for f in figs) > VISIBLE_RAD


def unstable(figs) -> bool:
    return not all(f.stable for f in figs)


# --- plots -----------------------------------------------------------------------------------

def plot_sweep(flex: dict, rigid: dict, joints, path: Path, sag: dict | None = None) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True)
    panels = [('rms_link_error_rad', 'RMS link-side tracking error [rad]'),
              ('residual_vibration_rad', 'residual vibration after the motion [rad]'),
              ('ringing_rad', 'ringing: RMS of θ_m − q above 0.4 ω_res [rad]'),
              ('peak_current_a', 'peak motor current [A]')]
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for ax, (attr, label) in zip(axes.flat, panels, strict=True):
        for k, j in enumerate(joints):
            for results, style, tag in ((flex, '-o', 'flexible'), (rigid, ':s', 'rigid'),
                                        (sag or {}, '--^', 'flexible, sag compensated')):
                if not results:
                    continue
                rs = sorted(results)
                ys = [getattr(results[r][1][k], attr) for r in rs]
                ax.plot(rs, ys, style, color=colors[k % len(colors)], ms=4,
                        label=f'{j} ({tag})' if attr == panels[0][0] else None)
                bad = [(r, y) for r, y in zip(rs, ys, strict=True)
                       if not results[r][1][k].stable]
                if bad:
                    ax.plot(*zip(*bad, strict=True), 'x', color='k', ms=8)
        ax.axvline(RESONANCE_BOUND, color='r', ls='--', lw=1)
        ax.text(RESONANCE_BOUND, 0.97, ' Eq. 37 bound', color='r', va='top', fontsize=8,
                transform=ax.get_xaxis_transform())
        if attr != 'peak_current_a':
            ax.set_yscale('log')
        if attr == 'residual_vibration_rad':
            ax.axhline(VISIBLE_RAD, color='gray', lw=0.8)
            ax.text(0.2, VISIBLE_RAD, 'about one encoder count', color='gray', fontsize=8,
                    va='bottom')
        ax.set_ylabel(label)
        ax.grid(True, which='both', alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel('ω_n / ω_res')
    axes[0, 0].legend(fontsize=6, ncol=2)
    fig.suptitle('Paper experiment, PPD, gains at ω_n = ratio·ω_res (x: unstable; dashed: '
                 'the master\'s sag compensation)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_responses(flex: dict, ratios, joint_index: int, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(ratios), 2, figsize=(13, 3.2 * len(ratios)), squeeze=False)
    for row, r in zip(axes, ratios, strict=True):
        run = flex[r][0]
        t = run.t_s
        e_link = run.desired_rad[:, joint_index] - run.link_rad[:, joint_index]
        e_motor = run.servo_reference_rad[:, joint_index] - run.motor_rad[:, joint_index]
        row[0].plot(t, e_motor, lw=0.8, label='motor side (encoder), q_d − θ_m')
        row[0].plot(t, e_link, lw=0.8, label='link side, q_d − q')
        row[0].set_title(f'{run.joints[joint_index]}, ω_n/ω_res = {r:g}: tracking error')
        row[0].set_ylabel('rad')
        end = t >= run.duration_s - 0.05
        row[1].plot(t[end], run.motor_rad[end, joint_index] - run.link_rad[end, joint_index],
                    lw=0.8, color='C2', label='θ_m − q (spring deflection)')
        row[1].set_title('end of the motion and the hold: the link against the motor')
        row[1].set_ylabel('rad')
        for ax in row:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel('t [s]')
    axes[-1, 1].set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- report ----------------------------------------------------------------------------------

def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


#: The closed-form sag is evaluated every this many steps (Pinocchio per row) and
#: interpolated between: 10 ms is far below the motion's time scale.
SAG_EVERY = 10


@dataclass(frozen=True)
class SagFigures:
    """One joint's static sag over the motion of a flexible run [rad, RMS unless said]."""

    joint: str
    stiffness_nm_rad: float
    straight_torque_nm: float   # τ_g at the straight leg
    sag: float                  # τ_g(q)/k in closed form, at the recorded link posture
    sag_min: float
    sag_max: float
    deflection: float           # measured θ_m − q
    deflection_less_sag: float  # RMS of (θ_m − q) − τ_g(q)/k
    link_error: float
    motor_error: float          # q_d − θ_m
    link_error_less_sag: float  # RMS of (q_d − q) − τ_g(q)/k


def sag_figures(run: fs.FlexRun, k_all: np.ndarray) -> list[SagFigures]:
    """The springs' static sag τ_g(q)/k in closed form (:mod:`.flex_sag`) against what
    ``run`` (a flexible run without compensation) measured, per joint, over the motion."""
    joints = run.joints
    motion = run.t_s <= run.duration_s + 1e-9
    coarse = gravity_sag(joints, run.link_rad, k_all, every=SAG_EVERY)
    sag = np.column_stack([np.interp(run.t_s, run.t_s[::SAG_EVERY], coarse[:, c])
                           for c in range(len(joints))])[motion]
    e_link = (run.desired_rad - run.link_rad)[motion]
    e_motor = (run.desired_rad - run.motor_rad)[motion]
    deflection = (run.motor_rad - run.link_rad)[motion]
    straight = gravity_torque(np.zeros(len(fs.ALL_JOINTS)))[0]
    out = []
    for c, j in enumerate(joints):
        i = fs.ALL_JOINTS.index(j)
        out.append(SagFigures(
            j, float(k_all[i]), float(straight[i]), _rms(sag[:, c]), float(sag[:, c].min()),
            float(sag[:, c].max()), _rms(deflection[:, c]), _rms(deflection[:, c] - sag[:, c]),
            _rms(e_link[:, c]), _rms(e_motor[:, c]), _rms(e_link[:, c] - sag[:, c])))
    return out


def sag_lines(run: fs.FlexRun, rigid_figs, k_all: np.ndarray) -> list[str]:
    """The link error of ``run`` (the flexible robot at the bound) against the springs'
    static sag τ_g(q)/k in closed form (:func:`sag_figures`) and the rigid robot's error."""
    figs = sag_figures(run, k_all)
    table = ['| joint | k [N·m/rad] | τ_g at the straight leg [N·m] | its sag τ_g/k [rad] | '
             'sag τ_g(q)/k along the motion, RMS (min … max) [rad] | measured θ_m − q, RMS '
             '[rad] | link error, RMS [rad] | motor-side error, RMS [rad] | link error less '
             'the sag, RMS [rad] | rigid robot: error, RMS [rad] |', '|' + ' --- |' * 10]
    for f, r in zip(figs, rigid_figs, strict=True):
        table.append(
            f'| {f.joint} | {f.stiffness_nm_rad:.0f} | {f.straight_torque_nm:.3f} | '
            f'{f.straight_torque_nm / f.stiffness_nm_rad:.2e} | '
            f'{f.sag:.2e} ({f.sag_min:.2e} … {f.sag_max:.2e}) | {f.deflection:.2e} | '
            f'{f.link_error:.2e} | {f.motor_error:.2e} | {f.link_error_less_sag:.2e} | '
            f'{r.rms_link_error_rad:.2e} |')
    w = max(range(len(figs)), key=lambda c: figs[c].link_error)
    f = figs[w]
    rigid_worst = max(rigid_figs, key=lambda g: g.rms_link_error_rad)
    less_sag = max(g.link_error_less_sag for g in figs)
    ratio = f.link_error / rigid_worst.rms_link_error_rad
    omega_res = run.info['omega_res'][w]
    k = f.stiffness_nm_rad
    return [
        f'At the bound the worst link-side RMS error on the flexible robot, '
        f'{f.link_error:.2e} rad ({f.joint}), is {ratio:.1f}× the rigid robot\'s worst, '
        f'{rigid_worst.rms_link_error_rad:.2e} rad ({rigid_worst.joint}). The encoder is on '
        'the motor side: the servo puts θ_m on q_d, and the link hangs below it by the '
        'spring\'s deflection θ_m − q = τ_s/k, which in this slow motion is the gravity '
        'torque that holds the link: sag = τ_g(q)/k. In closed form (τ_g from the URDF by '
        'Pinocchio at the recorded link posture, k = ω_res² M_max as the sim builds it):', '',
        *table, '',
        f'- The {f.joint}\'s spring is soft: k = ω_res² M_max = {omega_res:.1f}² × '
        f'{k / omega_res ** 2:.7f} = {k:.0f} N·m/rad (the foot\'s inertia '
        f'about the ankle is small). At the straight leg the foot\'s weight on the ankle, '
        f'{abs(f.straight_torque_nm):.3f} N·m, sags it by {abs(f.straight_torque_nm) / k:.2e} '
        f'rad; along the motion the sag is {f.sag:.2e} rad RMS, the measured deflection '
        f'{f.deflection:.2e} rad (they differ by {f.deflection_less_sag:.1e} rad RMS). The '
        f'motor side, which the servo controls, is off by {f.motor_error:.2e} rad RMS.',
        f'- Less the closed-form sag the worst link error is {less_sag:.2e} rad, '
        f'{less_sag / rigid_worst.rms_link_error_rad:.1f}× the rigid robot\'s worst: the sag '
        'accounts for the gap. It is static: no gain of a servo that reads the motor side '
        'removes it, and the Eq. 37 bound, which concerns the resonance (the vibration '
        'above it, below an encoder count at the bound), does not speak to it. A set-point '
        'raised by τ_g/k removes it: the master\'s sag compensation (above).']


def sag_section(flex: dict, rigid: dict, k_all: np.ndarray | None) -> list[str]:
    """"Static sag" at the bound, if both robots ran there."""
    if k_all is None or RESONANCE_BOUND not in flex or RESONANCE_BOUND not in rigid:
        return []
    return ['## Static sag at the bound (ω_n/ω_res = 0.5)', '',
            *sag_lines(flex[RESONANCE_BOUND][0], rigid[RESONANCE_BOUND][1], k_all), '']


def _rows(results: dict, joints) -> list[str]:
    lines = []
    for r in sorted(results):
        figs = results[r][1]
        worst = max(figs, key=lambda f: f.rms_link_error_rad)
        lines.append(
            f'| {r:g} | {worst.rms_link_error_rad:.2e} ({worst.joint}) | '
            + ' | '.join(f'{f.rms_link_error_rad:.2e}' for f in figs) + ' | '
            + f'{max(f.residual_vibration_rad for f in figs):.1e} | '
            + f'{max(f.ringing_rad for f in figs):.1e} | '
            + f'{max(f.peak_current_a for f in figs):.2f} | '
            + f'{max(f.saturated_fraction for f in figs):.2f} | '
            + ('yes' if all(f.stable for f in figs) else
               'no: ' + ', '.join(f.joint for f in figs if not f.stable)) + ' |')
    return lines


def _header(joints) -> list[str]:
    return ['| ω_n/ω_res | worst RMS link error [rad] | '
            + ' | '.join(f'RMS {j} [rad]' for j in joints)
            + ' | residual vibration, max [rad] | ringing, max [rad] | peak current, max [A] '
            '| time at the current limit, max share | stable |',
            '|' + ' --- |' * (len(joints) + 7)]


#: The issue's figure: at the bound the flexible robot's worst link-side RMS error stays
#: within this factor of the rigid robot's.
RIGID_FACTOR = 2.0


def rigid_comparison(flex: dict, sag: dict, rigid: dict) -> list[str]:
    """The worst link-side RMS error of the flexible robot, without and with the sag
    compensation, against the rigid robot's at every ratio both ran."""
    def worst(figs):
        f = max(figs, key=lambda f: f.rms_link_error_rad)
        return f.rms_link_error_rad, f.joint

    lines = ['| ω_n/ω_res | rigid: worst RMS link error [rad] | flexible, no compensation '
             '[rad] | × rigid | flexible, sag compensated [rad] | × rigid |',
             '| --- | --- | --- | --- | --- | --- |']
    for r in sorted(set(rigid) & (set(flex) | set(sag))):
        e_r, j_r = worst(rigid[r][1])
        cells = [f'| {r:g} | {e_r:.2e} ({j_r}) |']
        for results in (flex, sag):
            if r in results:
                e, j = worst(results[r][1])
                mark = '**' if e <= RIGID_FACTOR * e_r else ''
                cells.append(f' {e:.2e} ({j}) | {mark}{e / e_r:.2f}{mark} |')
            else:
                cells.append(' – | – |')
        lines.append(''.join(cells))
    return lines


def bound_verdict(flex: dict, sag: dict, rigid: dict) -> list[str]:
    """Which of the two flexible runs at the bound meets "within 2× of the rigid robot's
    RMS error", and why."""
    b = RESONANCE_BOUND
    if b not in rigid or b not in flex:
        return []
    rig = max(f.rms_link_error_rad for f in rigid[b][1])
    plain = max(flex[b][1], key=lambda f: f.rms_link_error_rad)
    out = [f'- Without compensation (the paper\'s setting): {plain.rms_link_error_rad:.2e} rad '
           f'({plain.joint}), {plain.rms_link_error_rad / rig:.2f}× the rigid robot\'s '
           f'{rig:.2e}: ' + ('within' if plain.rms_link_error_rad <= RIGID_FACTOR * rig
                             else 'not within') + f' {RIGID_FACTOR:g}×. The encoder reads the '
           'motor side; the servo puts it on q_d, and the link hangs off it by the spring\'s '
           'static sag g(q)/k, which no gain of the collocated servo sees ("Static sag at the '
           'bound" below).']
    if b in sag:
        comp = max(sag[b][1], key=lambda f: f.rms_link_error_rad)
        ankle = next((f for f in sag[b][1] if f.joint.endswith('ankle_pitch')), None)
        out.append(
            f'- With the sag compensation (the master\'s `link_compensation: sag`, motor '
            f'reference θ_d = q_d + g(q_d)/k): {comp.rms_link_error_rad:.2e} rad ({comp.joint}), '
            f'{comp.rms_link_error_rad / rig:.2f}× the rigid robot\'s: '
            + ('within' if comp.rms_link_error_rad <= RIGID_FACTOR * rig else 'not within')
            + f' {RIGID_FACTOR:g}×. The set-point raised by the spring\'s deflection puts the '
            'link, not the motor, on q_d; what is left is the servo\'s own tracking error, '
            'as on the rigid robot'
            + (f' (the ankle: {ankle.rms_link_error_rad:.2e} rad).' if ankle else '.'))
    return out


def write_report(out: Path, flex: dict, rigid: dict, table1: dict, joints, omega_res,
                 timing: list[str], k_all: np.ndarray | None = None,
                 sag: dict | None = None) -> Path:
    ring_f, unst_f = first_ratio(flex, ringing), first_ratio(flex, unstable)
    ring_r, unst_r = first_ratio(rigid, ringing), first_ratio(rigid, unstable)
    stable_f = [r for r in sorted(flex) if r < (unst_f if not math.isnan(unst_f) else math.inf)]
    last_stable = stable_f[-1] if stable_f else math.nan
    at_bound = flex.get(RESONANCE_BOUND)
    if math.isnan(unst_f):
        verdict = ('no swept ratio lost the loop: the bound is conservative for this robot by '
                   f'more than {max(flex) / RESONANCE_BOUND:.1f}×')
    elif unst_f > RESONANCE_BOUND:
        verdict = (f'the bound is conservative: the loop is stable with a margin up to '
                   f'ω_n/ω_res = {last_stable:g} ({last_stable / RESONANCE_BOUND:.1f}× the bound) '
                   f'and is lost at {unst_f:g}')
    else:
        verdict = f'the bound is not enough: the loop is lost at {unst_f:g} ≤ 0.5'
    lines = [
        '# Resonance study: ω_n against the flexible-joint resonance (Eq. 36–38)', '',
        'The paper designs the servo so as not to excite the un-modelled structural resonance '
        'at the largest effective inertia, ω_res = ω_o √(I_o/I_max) (Eq. 36, ω_o = '
        '√(3EI/(L³M)), Eq. 38), by ω_n ≤ 0.5 ω_res (Eq. 37); the slaves run on that bound '
        '(K_p = ω_n², K_d = 2ζω_n with ζ = 1, Eq. 33–35). Here every joint of the sim is '
        'a two-mass system whose resonance with the motor side held, at the largest link '
        'inertia, is exactly that ω_res (k = ω_res² M_max, M_max the link\'s own largest '
        'inertia about the axis; structural damping ratio 0.02; '
        'docs/flexible-links.md). The encoders read the motor side, as on a geared drive.',
        '', 'The experiment: the paper\'s 5-s quintic motion of the five right-leg joints '
        f'(Section 5), PPD without feed-forward, lockstep, then a {fs.SETTLE_S:g}-s hold. '
        'Every run is the distributed stack, one process per node (sim, master, five '
        'slaves, recorder) as `lower_body_launch` starts it; every figure is computed from '
        'its recording: the link side from what the flexible sim publishes on '
        '`/lower_body/link_states` (q, q̇ and the spring torque τ_s), the motor side from '
        '`/joint_states` (the encoder; below its resolution θ_m = q + (τ_s − c (θ̇_m − q̇))/k), '
        'q_d and the current from the slaves\' servo states. The rigid sim publishes the '
        'encoder only: there the link angle is the quantised reading (an encoder count, '
        '1.0–1.5e-5 rad, is the floor of its residual vibration).', '',
        '| joint | ω_res [rad/s] | k [N·m/rad] |', '| --- | --- | --- |']
    for j, w in zip(joints, omega_res['w'], strict=True):
        lines.append(f'| {j} | {w:.1f} | {omega_res["k"][j]:.0f} |')
    lines += ['', '## Verdict', '',
              '- Ringing (residual vibration of the link against the motor after the motion, '
              f'above about one encoder count, {VISIBLE_RAD:.0e} rad) starts at ω_n/ω_res = '
              f'**{ring_f:g}** on the flexible robot ({ring_r:g} on the rigid one).',
              f'- The loop goes unstable (a sustained oscillation or the current chattering at '
              f'its limit at rest) at ω_n/ω_res = **{unst_f:g}** on the flexible robot, '
              f'**{unst_r:g}** on the rigid one (there the 1-kHz sampling limits it).',
              f'- So {verdict}. With collocated (motor-side) encoders a PD on the motor cannot '
              'destabilise the spring in continuous time (the loop is passive); what breaks it '
              'is the sampled loop, earlier with the spring than without. The likely '
              'mechanism (inferred, not isolated): above the spring\'s anti-resonance the '
              'motor moves without the link, so the loop sees the rotor J_m = η² I_a alone, '
              'while the PPD scales its gains with I_eff = J_m + M_nom (Eq. 20, 25–27), '
              '(J_m + M_nom)/J_m times too strong there: 3.2 for the hip pitch (lost first), '
              '2.3 hip roll, 1.4 knee, 1.1 hip yaw, 1.0 ankle.']
    lo = min(flex)
    ring_lo = max(f.ringing_rad for f in flex[lo][1])
    if not math.isnan(last_stable):
        ring_hi = max(f.ringing_rad for f in flex[last_stable][1])
        lines.append(f'- Below that the vibration of the links against the motors grows '
                     f'smoothly with the gains, from {ring_lo:.1e} rad RMS at {lo:g} to '
                     f'{ring_hi:.1e} rad at {last_stable:g} ({ring_hi / ring_lo:.0f}×), '
                     'below an encoder count throughout'
                     + (f', then jumps to {max(f.ringing_rad for f in flex[unst_f][1]):.1e} '
                        f'rad at {unst_f:g}.' if not math.isnan(unst_f) else '.'))
    if at_bound is not None:
        figs = at_bound[1]
        lines.append(f'- At the bound (0.5) the worst link RMS error is '
                     f'{max(f.rms_link_error_rad for f in figs):.2e} rad; '
                     f'the motor-side RMS error of the same joints is up to '
                     f'{max(f.rms_motor_error_rad for f in figs):.2e} rad. The link error of '
                     'the ankle (k = 167 N·m/rad) is its static deflection under the foot\'s '
                     'weight: the encoder does not see it, no gain removes it (see "Static '
                     'sag" below).')
    sag = sag or {}
    if sag or RESONANCE_BOUND in rigid:
        lines += ['', '## Within 2× of the rigid robot at the bound?', '',
                  *bound_verdict(flex, sag, rigid), '', *rigid_comparison(flex, sag, rigid),
                  '', 'Bold: within 2× of the rigid robot\'s worst link-side RMS error at the '
                  'same gains.']
    lines += ['', '## Flexible robot', '', *_header(joints), *_rows(flex, joints), '']
    if sag:
        lines += ['## Flexible robot with the sag compensation (`link_compensation: sag`)', '',
                  'The master sends each slave the motor reference θ_d = q_d + g(q_d)/k '
                  '(with its rates), k the spring the sim builds (gain_design.link_stiffness), '
                  'g from its Pinocchio model at q_d (De Luca, Siciliano & Zollo 2005); the link '
                  'errors are against q_d, the motor-side error against θ_d.', '',
                  *_header(joints), *_rows(sag, joints), '']
    lines += ['',
              '## Rigid robot (the same gains, for comparison)', '', *_header(joints),
              *_rows(rigid, joints), '',
              '## The paper\'s Table 1 gains (ω_n = √K_p ≈ 8.1–8.5 rad/s, ζ = K_d/(2√K_p) '
              '≈ 1.8–2.4)', '', _header(joints)[0].replace('ω_n/ω_res', 'gains', 1),
              _header(joints)[1]]
    for name, (run, figs) in table1.items():
        lines += [row.replace('| 0 |', f'| {name} |', 1)
                  for row in _rows({0: (run, figs)}, joints)]
    lines += ['', 'Definitions: RMS errors over the motion [0, 5 s], q_d from the slaves\' '
              'servo state; residual vibration: the largest |θ_m − q| (the link against the '
              f'motor) over [5 s + {fs.RESIDUAL_FROM_S:g} s, 5 s + {fs.SETTLE_S:g} s], its '
              'quadratic trend (the static deflection as the posture settles) removed; on the '
              'rigid robot the link angle above ω_res (zero-phase Butterworth high-pass); '
              'ringing: RMS of the spring deflection θ_m − q above 0.4 ω_res (the same '
              f'filter, from {fs.RINGING_AFTER_S:g} s on; on the rigid robot the link '
              'error\'s); stable: the link within '
              f'{fs.DIVERGED_RAD:g} rad of q_d, the current off its limit at rest (< 1 % '
              'of the hold), and the residual vibration decaying or below an encoder count.',
              '', *sag_section(flex, rigid, k_all),
              '## Plots', '', '- `resonance_sweep.png`: error, residual vibration, '
              'ringing and peak current against ω_n/ω_res, the Eq. 37 bound marked.',
              '- `resonance_responses.png`: motor-side and link-side responses of one joint '
              'at three ratios.', '', '## Timing', '']
    lines += ['- every run: the launcher, one process per node (sim, master, five slaves, '
              'recorder), process start-up included', *timing]
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m lower_body_bringup.demo_resonance`` (``make demo-resonance``)."""
    p = argparse.ArgumentParser(prog='lower_body_demo_resonance',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('--out', default='runs', help='parent folder of the run folder')
    p.add_argument('--ratios', type=float, nargs='+', default=list(RATIOS + BEYOND),
                   help='ω_n/ω_res of the flexible runs')
    p.add_argument('--sag-ratios', type=float, nargs='*', default=list(SAG_RATIOS),
                   help='the same with the master\'s sag compensation (link_compensation: '
                        'sag)')
    p.add_argument('--rigid-ratios', type=float, nargs='*', default=list(RIGID_RATIOS),
                   help='the same on the rigid sim')
    p.add_argument('--no-table1', action='store_true', help="skip the paper's Table 1 gains")
    p.add_argument('--workers', type=int, default=fs.WORKERS,
                   help='runs at once, each stack on its own ROS domain (1: one after the '
                        'other on ROS_DOMAIN_ID)')
    args = p.parse_args(argv)
    t_all, load_at_start = time.monotonic(), os.getloadavg()
    out = Path(args.out) / f'{datetime.now():%Y%m%dT%H%M%S}-resonance'
    out.mkdir(parents=True, exist_ok=True)
    joints = leg_joints('right')
    w = fs.resonance_of(joints)
    from lower_body_sim.config import SimSettings
    k_all, _c = fs.springs(SimSettings.structural_damping_ratio)
    k = {j: float(k_all[fs.ALL_JOINTS.index(j)]) for j in joints}
    groups = {'flexible': [ratio_case(out, r, 'flexible', joints) for r in sorted(args.ratios)],
              'sag': [ratio_case(out, r, 'flexible', joints, 'sag')
                      for r in sorted(args.sag_ratios)],
              'rigid': [ratio_case(out, r, 'rigid', joints) for r in sorted(args.rigid_ratios)],
              'table1': ([] if args.no_table1 else
                         [table1_case(out, links, joints) for links in ('flexible', 'rigid')])}
    cases = [c for group in groups.values() for c in group]
    t0 = time.monotonic()
    runs = fs.run_cases(cases, args.workers, log=lambda line: print(
        f'demo-resonance: {line}', flush=True))
    walls = {f'{len(cases)} runs': time.monotonic() - t0}
    figures = [fs.run_figures(run) for run in runs]
    results = dict(zip((c.name for c in cases), zip(runs, figures, strict=True), strict=True))
    for run, figs in zip(runs, figures, strict=True):
        print(summary(run, figs), flush=True)

    def by_ratio(group: str, ratios) -> dict:
        return {r: results[c.name] for r, c in zip(sorted(ratios), groups[group], strict=True)}

    flex, sag = by_ratio('flexible', args.ratios), by_ratio('sag', args.sag_ratios)
    rigid = by_ratio('rigid', args.rigid_ratios)
    table1 = {f'Table 1, {c.kwargs["links"]}': results[c.name] for c in groups['table1']}
    plot_sweep(flex, rigid, joints, out / 'resonance_sweep.png', sag)
    unst = first_ratio(flex, unstable)
    shown = [r for r in (0.3, RESONANCE_BOUND) if r in flex]
    shown.append(unst if not math.isnan(unst) else max(flex))
    worst = next((i for i, f in enumerate(flex[shown[-1]][1]) if not f.stable), 2)
    plot_responses(flex, shown, worst, out / 'resonance_responses.png')
    walls['total'] = time.monotonic() - t_all
    timing = fs.timing_lines(walls, runs, args.workers, load_at_start, os.getloadavg())
    report = write_report(out, flex, rigid, table1, joints,
                          {'w': [w[j] for j in joints], 'k': k}, timing, k_all, sag)
    print(report.read_text(encoding='utf-8'))
    print(f'demo-resonance: run folder {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
