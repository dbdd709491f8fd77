"""Which joint-state stamps the master believes (lower_body_master.stamps) and how refused
inputs are counted and logged (lower_body_master.rejections)."""
from __future__ import annotations

import pytest
from lower_body_master.config import (
    LOCKSTEP_STAMP_TOLERANCE_S,
    REALTIME_STAMP_TOLERANCE_S,
    STREAM_CONFIRM_STATES,
)
from lower_body_master.rejections import FUTURE_STAMPS, TRAJECTORIES, Rejections
from lower_body_master.stamps import StampGate, Verdict

MS = 1_000_000
S = 1_000_000_000
FAR = (2**31 - 1) * S  # a stamp of sec = 2^31 - 1
LOCK_TOL = round(LOCKSTEP_STAMP_TOLERANCE_S * S)
RT_TOL = round(REALTIME_STAMP_TOLERANCE_S * S)
EPOCH = 1_700_000_000 * S  # a ROS clock (system time) well after any sim time here


def lockstep() -> StampGate:
    return StampGate(True, LOCK_TOL, STREAM_CONFIRM_STATES)


def realtime() -> StampGate:
    return StampGate(False, RT_TOL, STREAM_CONFIRM_STATES)


def check(gate: StampGate, t: int, horizon: int | None = None, steady: int = 0) -> Verdict:
    return gate.check(t, horizon_ns=horizon, steady_ns=steady, clock_ns=EPOCH)


def test_lockstep_believes_nothing_beyond_the_step_in_flight():
    gate = lockstep()
    assert gate.newest_plausible_ns(None, 0, EPOCH) == LOCK_TOL  # step 0 before any state
    assert check(gate, FAR) is Verdict.FUTURE
    assert check(gate, 5 * MS) is Verdict.ACCEPTED
    # the step in flight: the newest state, or the end of the set-points sent if later
    assert gate.newest_plausible_ns(15 * MS, 0, EPOCH) == 15 * MS + LOCK_TOL
    assert check(gate, 15 * MS + LOCK_TOL, horizon=15 * MS) is Verdict.ACCEPTED
    assert check(gate, FAR, horizon=15 * MS) is Verdict.FUTURE


def test_a_rejected_stamp_changes_nothing_the_gate_holds():
    gate = lockstep()
    check(gate, 50 * MS)
    assert check(gate, FAR, horizon=60 * MS) is Verdict.FUTURE
    assert gate.newest_ns == 50 * MS
    assert check(gate, 55 * MS, horizon=60 * MS) is Verdict.ACCEPTED


def test_realtime_bounds_by_the_clock_first_then_by_the_steady_time_elapsed():
    gate = realtime()
    assert check(gate, FAR) is Verdict.FUTURE  # beyond the ROS clock (2^31 s is 2038)
    assert check(gate, EPOCH + RT_TOL + 1) is Verdict.FUTURE
    assert check(gate, 2 * S, steady=100 * S) is Verdict.ACCEPTED  # anchors (2 s, 100 s)
    # 3 s of steady time later the stream can be at most 3 s further, plus the tolerance
    assert check(gate, 5 * S + RT_TOL, steady=103 * S) is Verdict.ACCEPTED
    assert check(gate, 5 * S + RT_TOL + 1 * MS, steady=103 * S) is Verdict.FUTURE


def test_stray_future_states_among_real_ones_are_never_believed():
    gate = lockstep()
    t = 0
    check(gate, t)
    for _ in range(3 * STREAM_CONFIRM_STATES):
        assert check(gate, FAR, horizon=t + 10 * MS) is Verdict.FUTURE
        t += 5 * MS
        assert check(gate, t, horizon=t + 5 * MS) is Verdict.ACCEPTED


@pytest.mark.parametrize('first', [None, 0], ids=['late master', 'starved master'])
def test_a_stream_that_moved_on_is_followed_after_enough_consistent_states(first):
    gate = lockstep()
    if first is not None:
        check(gate, first)
    ahead = 60 * S  # a master started into a running stack, or one whose slaves went on
    verdicts = [check(gate, ahead + k * 5 * MS, horizon=None if first is None else 10 * MS)
                for k in range(STREAM_CONFIRM_STATES)]
    assert verdicts == [Verdict.FUTURE] * (STREAM_CONFIRM_STATES - 1) + [Verdict.CONFIRMED]
    last = ahead + (STREAM_CONFIRM_STATES - 1) * 5 * MS
    assert gate.newest_ns == last
    assert check(gate, last + 5 * MS, horizon=last + 10 * MS) is Verdict.ACCEPTED


def test_future_states_that_do_not_form_one_stream_are_not_confirmed():
    gate = lockstep()
    check(gate, 0)
    for k in range(3 * STREAM_CONFIRM_STATES):  # each a second apart: beyond the tolerance
        assert check(gate, FAR - k * S, horizon=10 * MS) is Verdict.FUTURE


def test_rejections_are_counted_by_kind_with_the_last_reason_and_logged_throttled():
    r = Rejections(log_period_s=1.0)
    lines = [r.record(FUTURE_STAMPS, f'stamp {k}', now_s=0.1 * k) for k in range(12)]
    assert [k for k, line in enumerate(lines) if line] == [0, 10]  # once a second
    assert lines[10] == 'master: stamp 10 (rejected future_stamps so far: 11)'
    assert r.record(TRAJECTORIES, 'trajectory rejected: too fast', now_s=0.5)  # its own kind
    assert r.counts[FUTURE_STAMPS] == 12 and r.last[FUTURE_STAMPS] == 'stamp 11'
    assert r.total == 13 and r.last[TRAJECTORIES] == 'trajectory rejected: too fast'
