"""Which joint states are task ticks and which set-points each tick sends
(lower_body_master.task_tick)."""
from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np
import pytest
from lower_body_control.planner import HoldTask, Planner, ServoModel
from lower_body_master.config import MAX_CATCH_UP_PERIODS
from lower_body_master.task_tick import TaskTicker, measured_state
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS

JOINTS = ('right_hip_pitch', 'right_knee_pitch')
MS = 1_000_000
PERIOD_NS = 5 * MS


def ticker(lookahead: int = 1):
    """A ticker whose 'messages' are the set-points' stamps [ms], sent to ``sent``."""
    planner = Planner(JOINTS, 'ppd', PERIOD_NS, ServoModel.of_slaves(JOINTS, 'ppd'), None)
    sent: list[tuple[int, int]] = []
    tk = TaskTicker(planner, PERIOD_NS, lookahead, [lambda sp: sp.stamp_ns // MS] * 2,
                    lambda k, m: sent.append((k, m)),
                    max_catch_up_periods=MAX_CATCH_UP_PERIODS)
    return tk, sent


def state(t_ns: int, tk: TaskTicker) -> bool:
    """Feed a state as the master does; True if it was a tick."""
    if tk.skips(t_ns) or t_ns == tk.last_tick_ns:
        return False
    zeros = np.zeros(len(ALL_JOINTS))
    tk.take(t_ns, zeros, zeros)
    tk.tick(t_ns)
    return True


def stamps_ms(sent) -> list[int]:
    return [m for k, m in sent if k == 0]


def test_the_first_state_is_a_tick_then_the_first_at_or_after_each_period():
    tk, _sent = ticker()
    ticks = [t for t in range(3 * MS, 24 * MS, MS) if state(t, tk)]
    assert ticks == [3 * MS, 8 * MS, 13 * MS, 18 * MS, 23 * MS] and tk.ticks == 5


def test_a_state_stream_that_skipped_ticks_ticks_at_the_next_state():
    tk, _sent = ticker()
    state(0, tk)
    assert tk.skips(4 * MS) and not tk.skips(12 * MS)
    state(12 * MS, tk)
    assert tk.next_tick_ns == 15 * MS  # on the grid of the first tick


def test_each_tick_sends_the_setpoints_lookahead_periods_ahead_once():
    tk, sent = ticker(lookahead=2)
    state(0, tk)
    assert stamps_ms(sent) == [0, 5, 10]  # the first tick: every period up to t + 2 T
    state(5 * MS, tk)
    assert stamps_ms(sent) == [0, 5, 10, 15]
    assert tk.next_change_ns == 20 * MS  # the first set-point not sent yet


def test_a_gap_of_up_to_the_catch_up_bound_keeps_the_grid_of_the_first_tick():
    bound = MAX_CATCH_UP_PERIODS
    tk, _sent = ticker()
    state(1 * MS, tk)
    state(6 * MS, tk)  # the next tick is due at 11 ms
    state(11 * MS + (bound - 1) * PERIOD_NS, tk)  # 'bound' periods behind it
    assert tk.next_tick_ns == 11 * MS + bound * PERIOD_NS and tk.grid_restarts == 0
    state(tk.next_tick_ns + (bound + 1) * PERIOD_NS + 1 * MS, tk)  # one more, off the grid
    assert tk.grid_restarts == 1 and (tk.next_tick_ns - 1 * MS) % PERIOD_NS != 0


def test_a_jump_beyond_the_catch_up_bound_restarts_the_grid_at_the_state_at_once():
    tk, sent = ticker()
    state(1 * MS, tk)
    far = 2**31 * 1_000_000_000  # ~10^11 periods: stepping them would not end
    tick = threading.Thread(target=state, args=(far, tk), daemon=True)
    tick.start()
    tick.join(timeout=60.0)  # generous: it takes microseconds
    assert not tick.is_alive(), 'the tick after the jump does not end'
    assert tk.next_tick_ns == far + PERIOD_NS and tk.grid_restarts == 1
    assert stamps_ms(sent)[-2:] == [far // MS, far // MS + 5]  # planned from the state
    state(far + 7 * MS, tk)
    assert tk.next_tick_ns == far + 2 * PERIOD_NS  # on the new grid


def test_after_a_gap_longer_than_the_lookahead_planning_restarts_at_the_tick():
    tk, sent = ticker(lookahead=1)
    state(0, tk)
    state(20 * MS, tk)  # what was sent reaches 5 ms only
    assert stamps_ms(sent) == [0, 5, 20, 25]


def test_the_last_ticks_state_again_resends_what_still_covers_it():
    tk, sent = ticker(lookahead=1)
    state(0, tk)
    state(5 * MS, tk)
    sent.clear()
    tk.resend()
    assert sent == [(0, 5), (1, 5), (0, 10), (1, 10)]  # not the set-point of 0 ms


def test_a_pending_trajectory_starts_at_the_first_setpoint_not_sent_yet():
    tk, _sent = ticker(lookahead=1)
    state(0, tk)
    tk.pending_trajectory = HoldTask(np.array([0.1, 0.2]))
    state(5 * MS, tk)
    assert tk.planner.task_name == 'trajectory' and tk.planner.task_start_ns == 10 * MS
    assert tk.pending_trajectory is None


def test_a_pending_gait_period_is_dropped_when_not_walking():
    tk, _sent = ticker()
    tk.pending_period_s = 0.6
    state(0, tk)
    assert tk.pending_period_s is None and tk.planner.task_name == 'hold'


def test_before_any_tick_changes_take_effect_from_the_last_tick_stamp():
    tk, _sent = ticker()
    assert tk.next_change_ns == -1 and tk.q is None


@pytest.mark.parametrize('names, position, why', [
    (list(ALL_JOINTS)[:-1], [0.0] * (len(ALL_JOINTS) - 1),
     '/joint_states does not carry every joint of the table'),
    (list(ALL_JOINTS), [0.0] * (len(ALL_JOINTS) - 1),
     '/joint_states does not carry every joint of the table'),
    (list(ALL_JOINTS), [float('nan')] + [0.0] * (len(ALL_JOINTS) - 1),
     '/joint_states with non-finite values'),
])
def test_an_unusable_joint_state_is_rejected_saying_why(names, position, why):
    msg = SimpleNamespace(name=names, position=position, velocity=[0.0] * len(names))
    with pytest.raises(InvalidInputError, match=f'^{why}$'):
        measured_state(msg)


def test_a_joint_state_gives_positions_and_velocities_of_every_joint():
    n = len(ALL_JOINTS)
    q, v = measured_state(SimpleNamespace(name=list(ALL_JOINTS), position=list(range(n)),
                                          velocity=[1.0] * n))
    assert q.tolist() == list(range(n)) and v.tolist() == [1.0] * n
