"""The phase reset at touchdown: a late or early landing moves the pattern's clock by the
gain times the timing error (bounded), a bounce or a scuff moves nothing, and the task's
remaining footsteps and phases move with the clock."""
from __future__ import annotations

import math

import numpy as np
import pytest
from lower_body_control.ground_walk import GroundWalkParams, GroundWalkTask
from lower_body_control.walking.phase_reset import PhaseReset, PhaseResetParams
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS

PLANNED = {'right': [1.72, 2.52], 'left': [2.12]}


def _feed(reset, forces, t0=1.6, dt=0.005, delay=0.0):
    """Feed (right, left) force rows from ``t0``; the commands (time, delay)."""
    out = []
    for k, (right, left) in enumerate(forces):
        t = t0 + k * dt
        d = reset.update(t, t - delay, delay, {'right': right, 'left': left})
        if d is not None:
            out.append((round(t, 6), d))
    return out


def test_a_late_landing_delays_the_clock_by_the_gain_times_the_error():
    reset = PhaseReset(PLANNED, PhaseResetParams(gain=0.5, max_shift_s=0.03))
    # the right foot lifts at 1.6 s and lands 20 ms late, at 1.74 s
    rows = [(0.0, 340.0)] * 28 + [(100.0, 240.0)] * 4
    out = _feed(reset, rows)
    assert out == [(1.74, pytest.approx(0.010, abs=1e-12))]
    assert reset.events[0][1:3] == ('right', pytest.approx(0.02, abs=1e-12))


def test_the_shift_is_bounded_and_an_early_landing_advances_the_clock():
    reset = PhaseReset(PLANNED, PhaseResetParams(gain=1.0, max_shift_s=0.03))
    rows = [(0.0, 340.0)] * 10 + [(200.0, 140.0)] * 4  # lands at 1.65: 70 ms early
    assert _feed(reset, rows) == []  # outside the 60-ms window: a scuff
    reset = PhaseReset(PLANNED, PhaseResetParams(gain=1.0, max_shift_s=0.03))
    rows = [(0.0, 340.0)] * 20 + [(200.0, 140.0)] * 4  # 1.70: 20 ms early
    assert _feed(reset, rows, delay=0.005) == [(1.7, pytest.approx(0.005 - 0.02 - 0.005))]
    reset = PhaseReset(PLANNED, PhaseResetParams(gain=1.0, max_shift_s=0.01))
    assert _feed(reset, rows) == [(1.7, pytest.approx(-0.01))]


def test_a_bounce_after_the_landing_resets_nothing():
    reset = PhaseReset(PLANNED)
    rows = [(0.0, 340.0)] * 24 + [(100.0, 240.0)] * 2 + [(0.0, 340.0)] * 4 \
        + [(100.0, 240.0)] * 4
    assert len(_feed(reset, rows)) == 1


def test_the_task_moves_its_footsteps_and_phase_with_the_clock():
    task = GroundWalkTask(ALL_JOINTS, GroundWalkParams(n_steps=3, settle_s=0.2))
    first = task.pattern.plan.swings[0]
    assert task.phase(first.lift_off_s) == pytest.approx([0.0, math.pi])
    assert task.phase(first.lift_off_s + 0.4)[0] == pytest.approx(math.pi)
    task.shift(1.0, 0.03, 0.2)
    assert task.phase(first.lift_off_s + 0.03) == pytest.approx([0.0, math.pi])
    np.testing.assert_allclose(task.pattern_sample(first.touchdown_s + 0.03).soles['right'].pose,
                               task.pattern.sample(first.touchdown_s).soles['right'].pose)


def test_bad_parameters_are_refused():
    for kwargs in ({'gain': 0.0}, {'gain': 1.5}, {'on_n': 5.0, 'off_n': 10.0},
                   {'blend_s': 0.0}, {'window_s': math.nan}):
        with pytest.raises(InvalidInputError, match='phase-reset'):
            PhaseResetParams(**kwargs)
