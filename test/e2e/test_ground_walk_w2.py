"""The free 3-D walk through the distributed stack (configuration W2): the ``ankle_roll``
robot (twelve slaves) on the sim's free base (``base: floating``), the master's
``ground_walk`` with the CoM's lateral sway, the six-joint leg IK, the CoM-ZMP feedback in x
and y, and in ``ctc`` the free-flyer feed-forward; lockstep, ``ppd`` and ``ctc``.

Shorter than the demo (``make demo-walk``, ``make demo-turn``: 20 steps, the figures of the
brief): 8 straight steps per mode, a turn of 45° over six steps from step 2 and three steps
after it (``ppd``), and a 2.5-s rerun. Every figure is measured on the physics (the sim's
ground truth, :class:`lower_body_bringup.ground_truth.GroundTruthLog`; no controller reads
it).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from lower_body_bringup.ground_truth import heading_change, walk_metrics
from lower_body_bringup.walk_configs import GAIT_PERIOD_S, run, spec, turn_start_s

STEPS = 8
TURN_STEPS = 10  # 45° over steps 2-7, then three steps and the closing one
TURN = {'walk_turn_first_step': 2}
START_S = 0.1  # after the sim's settle onto the soles
RERUN_STEPS = 2500
HIP_YAW_DEG = 3.0


@pytest.fixture(scope='module')
def runs():
    return {mode: run(spec('w2', mode, STEPS), 300.0) for mode in ('ppd', 'ctc')}


@pytest.fixture(scope='module')
def metrics(runs):
    return {mode: walk_metrics(log, START_S) for mode, (log, _m, _w) in runs.items()}


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_it_walks_free_without_falling(metrics, runs, mode):
    m = metrics[mode]
    assert not m.fell, m.fall_reason
    assert m.steps >= STEPS + 1, m.touchdowns_s  # and the closing step
    assert m.min_height_fraction > 0.95
    landings = sorted((t, side) for side, ts in m.touchdowns_s.items() for t in ts)
    assert all(a[1] != b[1] for a, b in zip(landings, landings[1:]))  # the feet alternate
    log = runs[mode][0]
    assert m.max_roll_rad < math.radians(3.0) and m.max_pitch_rad < math.radians(3.0)
    assert abs(log.yaw[-1]) < math.radians(5.0)  # it keeps its heading


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_it_walks_forward_and_sways_over_the_stance_foot(metrics, runs, mode):
    m = metrics[mode]
    assert m.distance_m == pytest.approx(STEPS * 0.1, abs=0.05)  # the plan's 0.8 m
    pelvis = np.array(runs[mode][0].pelvis)
    assert abs(pelvis[-1, 1]) < 0.03  # no lateral drift
    assert np.ptp(pelvis[:, 1]) > 0.04  # free in y: the pelvis sways over each stance foot


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_the_stance_foot_does_not_slip(metrics, mode):
    assert metrics[mode].max_slip_m < 0.01, metrics[mode].slip_per_step_m


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_the_zmp_stays_in_the_support_polygon(metrics, mode):
    """The ZMP of the measured wrenches against the loaded soles' convex hull: never beyond
    it by more than a rocking sole's edge moves from its flat corners (2 mm), and well inside
    most of the time."""
    m = metrics[mode]
    assert m.zmp_margin_m > -2e-3
    assert np.median(m.zmp_margins_m) > 0.01


def test_no_sensor_reading_was_late_and_a_rerun_is_the_same_bit_for_bit(runs):
    assert all(master.ground.sensors.late == 0 for _log, master, _w in runs.values())
    again, _master, _wall = run(spec('w2', 'ppd', STEPS, sim={'max_steps': RERUN_STEPS}),
                                300.0)
    first = runs['ppd'][0]
    n = len(again.t_s)
    assert n >= RERUN_STEPS - 1
    assert np.array_equal(np.array(again.pelvis), np.array(first.pelvis[:n]))
    assert np.array_equal(np.array(again.yaw), np.array(first.yaw[:n]))
    for side in ('right', 'left'):
        assert np.array_equal(np.array(again.force[side]), np.array(first.force[side][:n]))


def test_the_sudden_turn_changes_the_heading_and_the_walk_goes_on():
    """45° of heading by the hip yaws over six steps (three gait periods): at least 30° of
    it within those three periods, measured on the pelvis; then the walk goes on."""
    log, master, _wall = run(spec('w2-turn', 'ppd', TURN_STEPS, master=TURN), 300.0)
    m = walk_metrics(log, START_S)
    assert not m.fell, m.fall_reason
    assert m.steps >= TURN_STEPS + 1
    start = turn_start_s(master.planner.task)
    window = 3 * GAIT_PERIOD_S
    assert math.degrees(heading_change(log, start, start + window)) >= 30.0
    assert math.degrees(log.yaw[-1]) == pytest.approx(45.0, abs=8.0)
    after = [t for ts in m.touchdowns_s.values() for t in ts if t > start + window]
    assert len(after) >= 3
    assert m.max_slip_m < 0.01, m.slip_per_step_m
    assert m.zmp_margin_m > -2e-3
    # the hip yaws did the turning (the pelvis turns over each stance foot by its hip yaw)
    task = master.planner.task
    for side in ('right', 'left'):
        yaw = task.table.q[:, task.robot.index(f'{side}_hip_yaw')]
        assert np.abs(yaw).max() > math.radians(HIP_YAW_DEG), side
