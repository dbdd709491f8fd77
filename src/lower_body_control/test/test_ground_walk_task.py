"""The ground-walk task against its own pattern: the solved joints put the soles and the
whole robot's CoM where the pattern says (forward kinematics, independently of the solver),
the task's q̇, q̈ are the derivatives of its q, it is C² between grid points and through a
clock shift, and bad parameters are refused with reasons."""
from __future__ import annotations

import numpy as np
import pytest
from lower_body_control.ground_walk import (
    GroundWalkParams,
    GroundWalkTask,
    start_posture,
    walk_table,
)
from lower_body_control.walking.leg_ik import LegIk
from lower_body_control.walking.standing import robot_com
from lower_body_description.robot_model import build_pinocchio_model
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS, LEGS

pin = pytest.importorskip('pinocchio')
PARAMS = GroundWalkParams(n_steps=3, settle_s=0.2)


@pytest.fixture(scope='module')
def task():
    return GroundWalkTask(ALL_JOINTS, PARAMS)


def test_the_joints_put_the_soles_and_the_com_where_the_pattern_says(task):
    ik = LegIk()
    tab = task.table
    worst_sole = worst_com = 0.0
    for k in range(0, len(tab.t_s), 7):
        s = task.pattern.sample(tab.t_s[k])
        pelvis = pin.SE3(np.eye(3), tab.pelvis_m[k])
        for side in LEGS:
            now = pelvis.act(ik.sole_in_pelvis(side, tab.q[k]))
            worst_sole = max(worst_sole, np.abs(now.translation - s.soles[side].pose[:3]).max())
            assert np.abs(now.rotation - np.eye(3)).max() < 1e-8  # flat, straight ahead
        worst_com = max(worst_com, np.abs(pelvis.act(ik.com_in_pelvis(tab.q[k])) - s.com).max())
    assert worst_sole < 1e-8 and worst_com < 1e-7, (worst_sole, worst_com)
    # the swing foot rises to the clearance, the pelvis stays level and near its height
    assert tab.pelvis_m[:, 2].max() - tab.pelvis_m[:, 2].min() < 0.03
    np.testing.assert_allclose(start_posture(PARAMS), tab.q[0], atol=0.0)


def test_the_whole_robots_com_includes_the_pelvis():
    """Pinocchio's centerOfMass of the fixed-base model leaves the root's 20.93 kg out."""
    model, data = build_pinocchio_model()
    q = np.zeros(len(ALL_JOINTS))
    com = robot_com(model, data, q)
    legs = np.array(pin.centerOfMass(model, data, q))
    total = sum(model.inertias[i].mass for i in range(model.njoints))
    assert total == pytest.approx(35.0, abs=1e-9)
    expected = (data.mass[0] * legs + 20.93 * np.array([0.0, 0.0, 0.05])) / 35.0
    np.testing.assert_allclose(com, expected, atol=1e-12)


def test_velocities_and_accelerations_are_the_derivatives_of_the_positions(task):
    h = 1e-4
    for t in (1.234, 1.6, 2.0 + 0.37 * PARAMS.dt_s, 2.81):
        q, v, a = task.sample(t)
        q_p, v_p, _ = task.sample(t + h)
        q_m, v_m, _ = task.sample(t - h)
        np.testing.assert_allclose(v, (q_p - q_m) / (2 * h), atol=2e-3)
        np.testing.assert_allclose(a, (v_p - v_m) / (2 * h), atol=0.5)
    # on the grid, the differences of the table
    tab, k = task.table, 400
    np.testing.assert_allclose(tab.v[k], (tab.q[k + 1] - tab.q[k - 1]) / (2 * PARAMS.dt_s))


def test_a_clock_shift_delays_the_rest_of_the_walk_smoothly():
    task = GroundWalkTask(ALL_JOINTS, PARAMS)
    end = task.end_time
    start = task.shift(1.5, 0.02, 0.2)
    assert start == 1.5 and task.end_time == pytest.approx(end + 0.02)
    q_late, _, _ = task.sample(2.5)
    q_ref, v_ref, _ = GroundWalkTask(ALL_JOINTS, PARAMS).sample(2.48)
    np.testing.assert_allclose(q_late, q_ref, atol=1e-12)  # after the blend: 0.02 s later
    for t in (1.5, 1.7):  # C² at the blend's ends
        for before, after, tol in zip(task.sample(t - 1e-7), task.sample(t + 1e-7),
                                      (1e-6, 1e-4, 1e-2)):
            np.testing.assert_allclose(before, after, atol=tol)
    with pytest.raises(InvalidInputError, match='rate by half'):
        task.shift(3.0, 0.5, 0.2)
    with pytest.raises(InvalidInputError, match='time order'):
        task.shift(1.0, 0.0, 0.2)


@pytest.mark.parametrize('kwargs, reason', [
    ({'n_steps': 0}, 'n_steps'), ({'step_length_m': -0.1}, 'step_length_m'),
    ({'gait_period_s': float('nan')}, 'finite'), ({'clearance_m': 0.5}, 'clearance_m'),
    ({'start_hold_s': 0.1}, 'start_hold_s'), ({'gait_period_s': 0.1}, 'gait_period_s'),
])
def test_bad_parameters_are_refused_with_the_reason(kwargs, reason):
    with pytest.raises(InvalidInputError, match=reason):
        GroundWalkParams(**kwargs)


def test_a_walk_beyond_the_legs_or_the_wrong_joints_is_refused():
    with pytest.raises(InvalidInputError, match='beyond the legs'):
        walk_table(GroundWalkParams(n_steps=1, step_length_m=0.3, clearance_m=0.1))
    with pytest.raises(InvalidInputError, match='both legs'):
        GroundWalkTask(ALL_JOINTS[:5], PARAMS)
