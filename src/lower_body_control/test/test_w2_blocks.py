"""The W2 walk's blocks on the ankle_roll robot: the six-joint leg IK reaches the whole sole
pose (its roll too), the free-flyer feed-forward equals the planarized one where the two
models are the same motion, and a turn spread over some of the steps."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from lower_body_control.walking.floating_dynamics import FloatingInverseDynamics
from lower_body_control.walking.footsteps import FootstepParams, plan_footsteps
from lower_body_control.walking.ground_dynamics import (
    PlanarizedInverseDynamics,
    ground_inverse_dynamics,
)
from lower_body_control.walking.leg_ik import LegIk, sole_pose, zxy_angles
from lower_body_control.walking.standing import standing_geometry, standing_posture
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ANKLE_ROLL, LEGS

pin = pytest.importorskip('pinocchio')


def test_six_joints_reach_the_whole_sole_pose_roll_included():
    ik = LegIk(robot=ANKLE_ROLL)
    geometry = standing_geometry(robot=ANKLE_ROLL)
    pelvis = pin.SE3(pin.utils.rotate('z', 0.1) @ pin.utils.rotate('x', 0.05),
                     np.array([0.02, 0.01, geometry.pelvis_height_m - 0.01]))
    q = standing_posture(robot=ANKLE_ROLL)
    for side in LEGS:
        base = geometry.sole_in_pelvis_m[side]
        target = sole_pose(base[0] + 0.04, base[1] + 0.02, 0.0, 0.15, 0.05)
        target.rotation = target.rotation @ pin.utils.rotate('x', 0.08)  # a rolled sole
        leg = ik.solve_leg(side, pelvis, target, q)
        assert leg.reached, leg
        q[[ANKLE_ROLL.index(j) for j in ANKLE_ROLL.leg_joints(side)]] = leg.q_rad
        now = pelvis.act(ik.sole_in_pelvis(side, q))
        np.testing.assert_allclose(now.translation, target.translation, atol=1e-8)
        np.testing.assert_allclose(now.rotation, target.rotation, atol=1e-8)
        assert leg.foot_roll_rad == pytest.approx(
            zxy_angles(pelvis.rotation.T @ target.rotation)[1], abs=1e-8)
    # five joints cannot: the paper robot's leg drops the roll and reports the one it gives
    paper = LegIk().solve_leg('right', pelvis, target, standing_posture())
    assert paper.reached and abs(paper.foot_roll_rad
                                 - zxy_angles(pelvis.rotation.T @ target.rotation)[1]) > 1e-3


def _reading(pitch: float, wrenches):
    """A ground reading (the fields of lower_body_master.ground_sensors.GroundReading): the
    pelvis pitched, pitching at 0.3 rad/s."""
    quat = (0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2))
    return SimpleNamespace(stamp_ns=0, pitch_rad=pitch, pitch_rate_rad_s=0.3,
                           wrenches=wrenches, orientation=quat, angular_velocity=(0.0, 0.3, 0.0))


class _Task:
    """A task whose planned pelvis moves in the sagittal plane only."""

    def pelvis_motion(self, _t):
        return np.zeros(3), np.array([0.2, 0.0, 0.01]), np.array([0.5, 0.0, -0.2])


def test_the_free_flyer_feedforward_is_the_planarized_one_in_the_sagittal_plane():
    rng = np.random.default_rng(5)
    wrenches = {side: rng.normal(0.0, 30.0, 6) for side in LEGS}
    free, planar = FloatingInverseDynamics('measured'), PlanarizedInverseDynamics('measured')
    for model in (free, planar):
        model.measure_reading(_reading(0.07, wrenches))
        model.at_task_time(_Task(), 0.0)
    q = standing_posture() + rng.normal(0.0, 0.05, 10)
    v, a = rng.normal(0.0, 0.5, 10), rng.normal(0.0, 2.0, 10)
    np.testing.assert_allclose(free.inverse_dynamics(q, v, a),
                               planar.inverse_dynamics(q, v, a), atol=1e-9)


def test_the_ground_model_follows_the_base_and_the_robot():
    assert isinstance(ground_inverse_dynamics('planarized'), PlanarizedInverseDynamics)
    free = ground_inverse_dynamics('floating', 'planned', ANKLE_ROLL)
    assert isinstance(free, FloatingInverseDynamics)
    assert free.model.nv == 6 + len(ANKLE_ROLL.all_joints)
    with pytest.raises(InvalidInputError):
        ground_inverse_dynamics('fixed')


def test_a_turn_spread_over_some_steps():
    p = FootstepParams(n_steps=10, turn_rad=math.radians(45.0), turn_first_step=3,
                       turn_steps=6)
    landed = plan_footsteps(p).steps[2:]  # after the two start footsteps
    yaws = [math.degrees(s.yaw_rad) for s in landed]
    np.testing.assert_allclose(yaws[:2], 0.0, atol=1e-12)     # steps 1-2 straight
    np.testing.assert_allclose(yaws[2:8], 7.5 * np.arange(1, 7), atol=1e-9)  # 3-8 turn
    np.testing.assert_allclose(yaws[8:], 45.0, atol=1e-9)     # then straight on
    # turn_steps 0 is the whole walk, as before
    whole = plan_footsteps(FootstepParams(n_steps=4, turn_rad=0.4)).steps[2:]
    np.testing.assert_allclose([s.yaw_rad for s in whole], [0.1, 0.2, 0.3, 0.4, 0.4],
                               atol=1e-15)
