"""Each leg's inverse kinematics against forward kinematics: along a whole planned walk
(footsteps, preview-control CoM, swing feet; straight and turning) every target is reached
to 1e-6 m / 1e-6 rad within the joint limits, the CoM where the plan puts it; a target
beyond the leg's reach or limits is reported, not hidden."""
from __future__ import annotations

import math

import numpy as np
import pytest
from lower_body_control.walking.footsteps import FootstepParams, plan_footsteps
from lower_body_control.walking.leg_ik import LegIk, sole_pose, zxy_angles
from lower_body_control.walking.pattern import WalkingPattern
from lower_body_control.walking.standing import standing_geometry, standing_posture
from lower_body_control.walking.zmp_preview import PreviewController, PreviewParams
from lower_body_msgs_py.joints import ALL_JOINTS, LEGS

pin = pytest.importorskip('pinocchio')
GEOMETRY = standing_geometry()


@pytest.fixture(scope='module')
def ik():
    return LegIk()


def walking_targets(params: FootstepParams, every_s: float = 0.02):
    """(t, CoM target, pelvis rotation, {side: sole SE3}) along a planned walk."""
    preview = PreviewController(PreviewParams(GEOMETRY.com_height_m, dt_s=0.005))
    pattern = WalkingPattern(plan_footsteps(params), preview, settle_s=0.5)
    for t in np.arange(0.0, pattern.end_s, every_s):
        s = pattern.sample(t)
        soles = {side: sole_pose(*s.soles[side].pose) for side in LEGS}
        yield t, s.com, pin.utils.rotate('z', s.heading_rad), soles


@pytest.mark.parametrize('turn_rad', [0.0, math.radians(30.0)])
def test_a_walks_targets_are_reached_within_the_limits(ik, turn_rad):
    params = FootstepParams(step_length_m=0.1, n_steps=4, turn_rad=turn_rad)
    q = standing_posture()
    guess = -GEOMETRY.com_in_pelvis_m + [0, 0, GEOMETRY.com_height_m]
    worst = np.zeros(3)
    for _, com, rotation, soles in walking_targets(params):
        pelvis, q, legs = ik.solve_com(com, rotation, soles, q, guess)
        guess = pelvis.translation
        for side in LEGS:
            assert legs[side].reached, (side, legs[side])
            # forward kinematics of the solution, independently of the solver's own error
            now = pelvis.act(ik.sole_in_pelvis(side, q))
            goal = soles[side]
            yaw, roll, pitch = zxy_angles(pelvis.rotation.T @ now.rotation)
            yaw_t, _, pitch_t = zxy_angles(pelvis.rotation.T @ goal.rotation)
            worst = np.maximum(worst, [np.abs(now.translation - goal.translation).max(),
                                       abs(math.remainder(yaw - yaw_t, 2 * math.pi)),
                                       abs(pitch - pitch_t)])
            assert roll == pytest.approx(legs[side].foot_roll_rad, abs=1e-12)
        assert np.all(q >= ik.lower) and np.all(q <= ik.upper)
        np.testing.assert_allclose(pelvis.act(ik.com_in_pelvis(q)), com, atol=1e-6)
    assert worst[0] < 1e-6 and worst[1] < 1e-6 and worst[2] < 1e-6, worst


def test_the_foot_roll_is_the_hip_roll(ik):
    q = standing_posture()
    q[ALL_JOINTS.index('left_hip_roll')] = 0.07
    q[ALL_JOINTS.index('left_hip_yaw')] = 0.2
    yaw, roll, pitch = zxy_angles(ik.sole_in_pelvis('left', q).rotation)
    assert (yaw, roll, pitch) == pytest.approx((0.2, 0.07, 0.0), abs=1e-12)


def test_the_standing_posture_is_its_own_solution(ik):
    q0 = standing_posture()
    pelvis = pin.SE3(np.eye(3), np.array([0.0, 0.0, GEOMETRY.pelvis_height_m]))
    soles = {side: pin.SE3(np.eye(3), pelvis.act(GEOMETRY.sole_in_pelvis_m[side]))
             for side in LEGS}
    guess = q0 + 0.1
    q, legs = ik.solve(pelvis, soles, guess)
    assert all(leg.reached for leg in legs.values())
    np.testing.assert_allclose(q, q0, atol=1e-8)


def test_a_target_out_of_reach_is_reported(ik):
    pelvis = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.9]))  # the leg is 0.74 m long
    far = sole_pose(0.0, -0.09, 0.0, 0.0)
    out = ik.solve_leg('right', pelvis, far, standing_posture())
    assert not out.reached
    assert 'right_knee_pitch' in out.at_limit           # the knee straightened to its stop
    assert abs(out.error[2]) > 0.1
    assert np.all(out.q_rad >= ik.lower[:5]) and np.all(out.q_rad <= ik.upper[:5])


def test_a_target_beyond_a_joint_limit_is_reported(ik):
    pelvis = pin.SE3(np.eye(3), np.array([0.0, 0.0, GEOMETRY.pelvis_height_m]))
    turned = sole_pose(0.04, -0.09, 0.0, -1.0)           # hip yaw stops at -0.5 rad
    out = ik.solve_leg('right', pelvis, turned, standing_posture())
    assert not out.reached and 'right_hip_yaw' in out.at_limit
    assert out.q_rad[0] == pytest.approx(-0.5)
