"""What the flexible-joint studies read from a recording, and the static sag they explain
the ankle's link error with (flex_recording.py, flex_sag.py; docs/flexible-links.md)."""
from __future__ import annotations

import numpy as np
import pytest
from lower_body_bringup import flex_study as fs
from lower_body_bringup.flex_recording import StateSeries, motor_angle
from lower_body_bringup.flex_sag import gravity_sag, gravity_torque
from lower_body_bringup.recorder import known_topics
from lower_body_bringup.stack import StackSpec
from lower_body_description.actuators import load_actuators
from lower_body_description.paths import urdf_path
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import ALL_JOINTS, leg_joints
from lower_body_sim.physics import FlexibleLowerBody

JOINTS = leg_joints('right')


@pytest.fixture(scope='module')
def body():
    b = FlexibleLowerBody(str(urdf_path()), load_actuators())
    b.hold_passive([j for j in ALL_JOINTS if j not in JOINTS])
    yield b
    b.close()


def _row(q, v, effort) -> StateSeries:
    return StateSeries(np.zeros(1, np.int64), q[None], v[None], effort[None], ALL_JOINTS)


def test_the_motor_angle_follows_from_what_the_sim_publishes(body):
    """θ_m = q + (τ_s − c (θ̇_m − q̇))/k from the link states (q, q̇, τ_s of the same
    state) and the encoders' unquantised speed θ̇_m is the physics' motor angle."""
    body.reset(np.full(len(ALL_JOINTS), 0.1))
    k, c = fs.springs(body.structural_damping_ratio)
    assert np.array_equal(k, body.stiffness_nm_rad)
    rng = np.random.default_rng(3)
    driven = [ALL_JOINTS.index(j) for j in JOINTS]
    for _ in range(200):
        tau = np.zeros(len(ALL_JOINTS))
        tau[driven] = rng.normal(0.0, 20.0, len(driven))
        body.step(tau)
        q, v = body.read()
        theta, omega = body.read_motor()
        got = motor_angle(_row(q, v, body.spring_nm), _row(theta, omega, np.zeros_like(q)),
                          k, c)[0]
        assert got[driven] == pytest.approx(theta[driven], abs=1e-15)


def test_the_closed_form_sag_is_the_springs_deflection_at_rest(body):
    """A reset pre-loads each spring with pybullet's gravity torque; Pinocchio's τ_g/k (the
    demo's closed form) is that deflection. At the straight leg the ankle carries the foot's
    weight at its centre of mass (URDF: 0.5075 kg, 0.04 m ahead of the axis)."""
    q0 = np.zeros(len(ALL_JOINTS))
    q0[ALL_JOINTS.index('right_hip_pitch')] = -0.3
    q0[ALL_JOINTS.index('right_knee_pitch')] = 0.6
    body.reset(q0)
    theta, _ = body.read_motor()
    q, _ = body.read()
    cols = [ALL_JOINTS.index(j) for j in JOINTS]
    sag = gravity_sag(JOINTS, q[cols][None], body.stiffness_nm_rad)[0]
    assert sag == pytest.approx((theta - q)[cols], rel=1e-6, abs=1e-12)
    ankle = ALL_JOINTS.index('right_ankle_pitch')
    # (the torque that holds the foot up: toes up, the negative sense about +y)
    assert gravity_torque(np.zeros(len(ALL_JOINTS)))[0, ankle] == pytest.approx(
        -0.5075 * 9.81 * 0.04, rel=1e-3)


@pytest.mark.parametrize('compensated', [True, False])
def test_the_sag_compensation_puts_the_link_on_q_d(body, compensated):
    """The motor sides held at the master's reference (link_compensation: sag, θ_d = q_d +
    g(q_d)/k), the links released at rest where the uncompensated servo leaves them, q_d
    less the sag: after 1.2 s the links rest on q_d within 1e-6 rad (the sag: up to
    1.2e-3 rad). With the motors held at q_d (no compensation) they hang off it by the sag."""
    from lower_body_control.dynamics import RigidBodyDynamics
    from lower_body_control.link_compensation import SagCompensation

    cols = [ALL_JOINTS.index(j) for j in JOINTS]
    q_d = np.zeros(len(ALL_JOINTS))
    q_d[cols] = (0.05, 0.1, -0.4, 0.7, -0.3)
    zero = np.zeros(len(JOINTS))
    sag = SagCompensation(JOINTS, RigidBodyDynamics.from_urdf()).offsets(q_d, q_d[cols], zero,
                                                                          zero)[0]
    start = q_d.copy()
    start[cols] -= sag
    body.reset(start)
    motor = q_d.copy()
    if compensated:
        motor[cols] += sag
    body.reset_motor(motor, np.zeros(len(ALL_JOINTS)))
    body.lock_motors(JOINTS)
    try:
        late = []
        for k in range(1500):
            body.step(np.zeros(len(ALL_JOINTS)))
            if k >= 1200:
                late.append(body.read()[0][cols])
    finally:
        body.lock_motors(JOINTS, False)
    error = np.abs(np.array(late) - q_d[cols]).max(axis=0)
    ankle = JOINTS.index('right_ankle_pitch')
    assert abs(sag[ankle]) > 1e-3
    if compensated:
        assert np.all(error < 1e-6), error
    else:
        assert error == pytest.approx(np.abs(sag), rel=2e-3, abs=1e-8)


def test_the_recorder_records_the_link_side_of_a_flexible_sim_only():
    def recorder_params(links):
        spec = StackSpec(record='x.mcap', extra={'sim': {'links': links}})
        return next(n for n in spec.nodes() if n.role == 'recorder').parameters

    assert recorder_params('flexible')['link_states'] is True
    assert recorder_params('rigid')['link_states'] is False
    assert topics.LINK_STATES in known_topics(JOINTS, link_states=True)
    assert topics.LINK_STATES not in known_topics(JOINTS)
