"""The physics the two flexible-joint demos report (docs/flexible-links.md), on short runs.

Resonance (demo_resonance): through the stack on the flexible sim, the paper experiment at
ω_n/ω_res = 0.5 (the Eq. 37 bound) is stable and its link vibrates against the motor by
less than an encoder count; at 1.5 the same gains that the rigid sim still tracks with
(its limit is the 1-kHz sampling, near 2) make the flexible loop oscillate: the spring
lowers the stability limit, and the bound sits well inside it.

Gear ratio (demo_gear_ratio): at η × 0.5 and × 2 on the rigid sim, the RMS tracking error
falls with η with the slope of the gear-study model (Eq. 17–19), within 0.3, for the
joints whose error the coupling sets (hip roll, hip pitch, knee, ankle).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from lower_body_bringup import demo_gear_ratio as gear
from lower_body_bringup import flex_study as fs
from lower_body_description.actuators import load_actuators
from lower_body_msgs_py.joints import leg_joints

JOINTS = leg_joints('right')
DURATION_S = 3.0  # a shorter motion than the paper's 5 s: the same physics, less wall time
# Every run here is in one process (the demos' launcher run is the same run bit for bit:
# test/e2e/test_flex_stack.py), for the speed.


def _run(tmp_path, ratio: float, links: str, compensation: str = 'none') -> fs.FlexRun:
    name = f'{links}-{compensation}-{ratio:g}'
    return fs.run_flexible(name, tmp_path / name, links=links, duration_s=DURATION_S,
                           settle_s=0.6, in_process=True, link_compensation=compensation,
                           joints_extra=fs.slave_overrides(fs.omega_n_at_ratio(JOINTS, ratio)))


def _ratio_run(tmp_path, ratio: float, links: str) -> list[fs.JointFigures]:
    return fs.run_figures(_run(tmp_path, ratio, links))


@pytest.fixture(scope='module')
def bound_run(tmp_path_factory) -> fs.FlexRun:
    """The flexible robot at the bound (ω_n/ω_res = 0.5), no compensation."""
    return _run(tmp_path_factory.mktemp('bound'), 0.5, 'flexible')


def test_the_flexible_loop_is_stable_at_the_bound_and_lost_where_the_rigid_one_is_not(
        tmp_path, bound_run):
    at_bound = fs.run_figures(bound_run)
    beyond = _ratio_run(tmp_path, 1.5, 'flexible')
    rigid_beyond = _ratio_run(tmp_path, 1.5, 'rigid')
    assert all(f.stable for f in at_bound)
    assert max(f.residual_vibration_rad for f in at_bound) < 2e-5  # about an encoder count
    assert not all(f.stable for f in beyond)
    assert (max(f.residual_vibration_rad for f in beyond)
            > 10 * max(f.residual_vibration_rad for f in at_bound))
    assert all(f.stable for f in rigid_beyond)
    # the ankle's soft spring (k = 167 N·m/rad) sags under the foot: a link error the
    # motor-side encoder never sees
    ankle = JOINTS.index('right_ankle_pitch')
    assert at_bound[ankle].rms_link_error_rad > 5 * at_bound[ankle].rms_motor_error_rad


def test_the_sag_sections_closed_form_is_the_measured_deflection(bound_run):
    """The report's "Static sag at the bound" (demo_resonance.sag_figures): the ankle's
    closed-form sag τ_g(q)/k at the recorded link posture (k = 167 N·m/rad, the foot's
    0.199 N·m at the straight leg) is its spring's measured deflection θ_m − q to within
    10 % RMS; what differs is the links' inertial deflection, a fifth of it or less in
    this 3-s motion. The sag is most of the ankle's link error, and less the sag every
    joint's link error is near the motor side's."""
    from lower_body_bringup.demo_resonance import sag_figures

    k_all, _c = fs.springs(0.02)
    figs = sag_figures(bound_run, k_all)
    ankle = next(f for f in figs if f.joint == 'right_ankle_pitch')
    assert ankle.stiffness_nm_rad == pytest.approx(167.0, abs=0.5)
    assert ankle.straight_torque_nm == pytest.approx(-0.5075 * 9.81 * 0.04, rel=1e-3)
    assert 8e-4 < ankle.sag < 1.4e-3
    assert ankle.deflection == pytest.approx(ankle.sag, rel=0.1)
    assert ankle.deflection_less_sag < 0.25 * ankle.sag
    assert ankle.link_error_less_sag < 0.25 * ankle.link_error
    yaw = next(f for f in figs if f.joint == 'right_hip_yaw')
    assert yaw.sag < 1e-12  # gravity does not load a vertical axis
    worst_motor = max(f.motor_error for f in figs)
    assert max(f.link_error_less_sag for f in figs) < 1.25 * worst_motor
    assert max(f.link_error for f in figs) > 1.25 * worst_motor  # the sag is the gap


def test_the_sag_compensation_puts_the_link_where_the_motor_was(tmp_path, bound_run):
    """With the master's sag compensation the servoed link tracks q_d as the motor side
    did without it: the ankle's link error falls from its sag (about 1e-3 rad) to the
    servo's own error; the worst joint's is within 2x of the uncompensated motor side's."""
    plain = fs.run_figures(bound_run)
    comp = fs.run_figures(_run(tmp_path, 0.5, 'flexible', 'sag'))
    ankle = JOINTS.index('right_ankle_pitch')
    assert plain[ankle].rms_link_error_rad > 7e-4
    assert comp[ankle].rms_link_error_rad < 0.25 * plain[ankle].rms_link_error_rad
    assert all(f.stable for f in comp)
    for p, c in zip(plain, comp, strict=True):
        assert c.rms_link_error_rad < 2 * max(p.rms_motor_error_rad, 1e-5), (p, c)
        # the spring still carries the weight: the motor side sits above the link, on θ_d
        assert c.rms_motor_error_rad < 1.5 * p.rms_motor_error_rad


def test_the_error_falls_with_the_gear_ratio_as_the_model_says(tmp_path, monkeypatch):
    monkeypatch.delenv('LOWER_BODY_DESCRIPTION_DIR', raising=False)
    records = load_actuators(joints=list(JOINTS))
    prof = gear.coupling(JOINTS)
    measured, model = {}, {}
    for s in (0.5, 2.0):
        desc = gear.write_description(tmp_path / f'description-x{s:g}', s)
        run = fs.run_flexible(f'x{s:g}', tmp_path / f'x{s:g}', links='rigid',
                              description=desc, in_process=True)
        for f in fs.run_figures(run):
            measured.setdefault(f.joint, []).append(f.rms_link_error_rad)
        for j in JOINTS:
            model.setdefault(j, []).append(
                gear.predict(records[j], prof[j], records[j].gear_ratio * s).error_bound_rad)
    for j in ('right_hip_roll', 'right_hip_pitch', 'right_knee_pitch', 'right_ankle_pitch'):
        m = math.log(measured[j][1] / measured[j][0]) / math.log(4.0)
        p = math.log(model[j][1] / model[j][0]) / math.log(4.0)
        assert m < 0 and p < 0, (j, m, p)
        assert m == pytest.approx(p, abs=0.3), (j, m, p)


def test_the_scaled_description_keeps_the_peak_torque_and_the_motor(tmp_path):
    base = load_actuators()
    gear.write_description(tmp_path, 0.25)
    scaled = load_actuators(tmp_path / 'config' / 'actuators.yaml')
    for j, r in base.items():
        s = scaled[j]
        assert s.gear_ratio == pytest.approx(0.25 * r.gear_ratio)
        assert s.peak_torque_nm == pytest.approx(r.peak_torque_nm)
        assert (s.rotor_inertia_kg_m2, s.torque_constant_nm_a, s.armature_resistance_ohm,
                s.voltage_limit_v) == (r.rotor_inertia_kg_m2, r.torque_constant_nm_a,
                                       r.armature_resistance_ohm, r.voltage_limit_v)


def test_the_demos_prediction_is_the_gear_study_at_each_ratio():
    """demo_gear_ratio predicts from lower_body_control.gear_study: the bound, current and
    voltage at a ratio are the study's at that ratio."""
    from lower_body_control.gear_study import gear_study

    records = load_actuators(joints=list(JOINTS))
    prof = gear.coupling(JOINTS)
    etas = np.array([30.0, 120.0, 480.0])
    for j in ('right_knee_pitch', 'right_hip_yaw'):
        study = gear_study(records[j], prof[j], etas)
        mine = [gear.predict(records[j], prof[j], e) for e in etas]
        assert [p.error_bound_rad for p in mine] == pytest.approx(list(study.error_bound_rad))
        assert [p.current_a for p in mine] == pytest.approx(list(study.current_a))
        assert [p.voltage_v for p in mine] == pytest.approx(list(study.voltage_v))
        # a larger gear ratio shrinks the coupling's error bound (Eq. 17-19)
        assert mine[0].error_bound_rad > mine[1].error_bound_rad > mine[2].error_bound_rad


def test_slave_overrides_and_ratios():
    recs = load_actuators(joints=list(JOINTS))
    w = fs.omega_n_at_ratio(JOINTS, 0.8, recs)
    res = fs.resonance_of(JOINTS)
    for j in JOINTS:
        assert w[j] == pytest.approx(0.8 * res[j])
    extra = fs.slave_overrides(w, {j: 1.0 for j in JOINTS})
    assert extra[f'slave:{JOINTS[0]}'] == {'natural_frequency_rad_s': w[JOINTS[0]],
                                           'damping_ratio': 1.0}
    assert dataclasses.is_dataclass(fs.JointFigures)


def test_band_pass_keeps_what_is_above_the_cut_and_drops_a_slow_ramp():
    t = np.arange(2000) * 1e-3
    fast = 1e-4 * np.sin(300.0 * t)
    x = 0.5 + 0.3 * t + 0.02 * t ** 2 + fast
    y = fs.band_pass(x, 1e-3, 100.0)
    assert np.abs(y - fast)[200:-200].max() < 1e-5
    assert fs.band_rms(x, 1e-3, 100.0) == pytest.approx(1e-4 / math.sqrt(2), rel=0.05)
