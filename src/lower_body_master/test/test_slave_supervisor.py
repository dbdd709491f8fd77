"""The master's view of its slaves (lower_body_master.supervisor): which are up, lost or
back, when they are braked and when they may be re-enabled."""
from __future__ import annotations

import pytest
from lower_body_master.supervisor import WAIT_LOG_PERIOD_S, SlaveSupervisor

KNEE, HIP = 'right_knee_pitch', 'right_hip_pitch'
NAMES = {KNEE: 'right_knee_pitch_slave', HIP: 'right_hip_pitch_slave'}
LEASE_S = 0.1
POLL_S = 0.05  # the master's poll period


class Log:
    def __init__(self):
        self.lines: list[tuple[str, str]] = []

    def info(self, msg):
        self.lines.append(('info', msg))

    def warning(self, msg):
        self.lines.append(('warning', msg))

    def error(self, msg):
        self.lines.append(('error', msg))


class Graph:
    """Every slave up (reading its set-points, alive, its lifecycle service reachable)
    unless a test says otherwise."""

    def __init__(self):
        self.alive_now = set(NAMES)
        self.readers = {j: [name] for j, name in NAMES.items()}
        self.unreachable: set[str] = set()
        self.transitions: list[tuple[str, str]] = []

    def alive(self, joint):
        return joint in self.alive_now

    def setpoint_readers(self, joint):
        return self.readers[joint]

    def heartbeat_writers(self, joint):
        return 1, 2

    def lifecycle_ready(self, joint):
        return joint not in self.unreachable

    def request_transition(self, joint, label):
        self.transitions.append((joint, label))


def supervisor(grace_s=0.0, awaiting=False, brake_after_s=0.5):
    graph, log, acts = Graph(), Log(), []
    sup = SlaveSupervisor(NAMES, LEASE_S, grace_s, brake_after_s, awaiting, now_s=0.0,
                          graph=graph, log=log, act=lambda j, what: acts.append((j, what)))
    return sup, graph, log, acts


def polled(sup, until_s: float, from_s: float = 0.0) -> None:
    """The master's poll timer (every POLL_S) from ``from_s`` to ``until_s``."""
    for k in range(round((until_s - from_s) / POLL_S) + 1):
        sup.poll(from_s + k * POLL_S)


def test_a_lapse_is_acted_on_at_once_without_grace_and_its_return_once():
    sup, graph, _log, acts = supervisor()
    polled(sup, 1.0)
    sup.on_liveliness(KNEE, False, now_s=1.0)
    assert acts == [(KNEE, 'lost')] and sup.lost == {KNEE}
    sup.on_liveliness(KNEE, True, now_s=1.5)
    sup.on_liveliness(KNEE, True, now_s=1.6)
    assert acts == [(KNEE, 'lost'), (KNEE, 'back'), (KNEE, None)] and not sup.lost


def test_a_lapse_seen_while_the_master_was_stalled_is_decided_two_leases_later():
    sup, graph, _log, acts = supervisor()
    sup.poll(0.0)
    sup.poll(1.0)  # a gap of 1 s between polls: the master itself was stalled
    graph.alive_now.discard(KNEE)
    sup.on_liveliness(KNEE, False, now_s=1.0)
    assert acts == [] and sup.suspect == {KNEE: 1.0} and not sup.lost
    sup.poll(1.15)  # less than two leases yet
    assert acts == []
    sup.poll(1.25)
    assert acts == [(KNEE, 'lost')] and sup.suspect == {}


def test_a_suspect_lapse_that_ends_is_forgotten_without_a_loss():
    sup, graph, _log, acts = supervisor()
    sup.poll(0.0)
    sup.poll(1.0)
    sup.on_liveliness(KNEE, False, now_s=1.0)
    sup.poll(1.05)  # the graph reads it alive again
    sup.poll(1.5)
    assert sup.suspect == {} and not sup.lost and (KNEE, 'lost') not in acts


def test_a_lost_slave_whose_back_event_was_missed_comes_back_by_poll():
    sup, graph, _log, acts = supervisor()
    polled(sup, 1.0)
    graph.alive_now.discard(KNEE)
    sup.on_liveliness(KNEE, False, now_s=1.0)
    polled(sup, 2.0, from_s=1.05)
    assert sup.lost == {KNEE}
    graph.alive_now.add(KNEE)  # alive again, but no event arrived
    sup.poll(2.05)
    assert acts[-1] == (KNEE, 'back') and not sup.lost


def test_in_lockstep_a_slave_is_lost_only_after_the_grace_period():
    sup, graph, _log, acts = supervisor(grace_s=2.0)
    polled(sup, 1.0)
    graph.alive_now.discard(KNEE)
    sup.on_liveliness(KNEE, False, now_s=1.0)
    polled(sup, 2.95, from_s=1.05)
    assert acts == [(KNEE, None)] and KNEE in sup.watch.silent and not sup.lost
    sup.poll(3.0)
    assert acts[-1] == (KNEE, 'lost')


def test_a_loss_stops_the_motion_once_and_records_when():
    sup, _graph, log, _acts = supervisor()
    assert sup.react(KNEE, 'lost', wall_s=10.0, tick_ns=7_000_000)
    assert sup.react(HIP, 'lost', wall_s=11.0, tick_ns=9_000_000)
    assert sup.lost_at_ns == 7_000_000  # the first loss stopped it
    assert log.lines[0] == ('error', f'master: slave {KNEE} lost: stopping the motion (hold, '
                                     'then brake after 0.5 s)')
    assert sup.events == [(10.0, KNEE, 'lost'), (11.0, HIP, 'lost')]
    assert not sup.react(KNEE, 'back', wall_s=12.0, tick_ns=10_000_000)
    assert log.lines[-1] == ('info', f'master: slave {KNEE} is back (call enable to resume)')
    assert not sup.react(KNEE, None, wall_s=13.0, tick_ns=10_000_000)
    assert len(sup.events) == 3


def test_a_loss_before_the_first_tick_is_recorded_at_task_time_0():
    sup, _graph, _log, _acts = supervisor()
    sup.react(KNEE, 'lost', wall_s=1.0, tick_ns=-1)
    assert sup.lost_at_ns == 0


def test_a_loss_before_the_task_started_stops_nothing():
    sup, _graph, log, _acts = supervisor(awaiting=True)
    assert not sup.react(KNEE, 'lost', wall_s=1.0, tick_ns=5)
    assert sup.lost_at_ns is None and sup.events == [(1.0, KNEE, 'lost')]
    assert log.lines == [('warning', f'master: slave {KNEE} lost before the task started')]


def test_brakes_are_due_brake_after_s_after_the_stop_and_only_once():
    sup, graph, log, _acts = supervisor(brake_after_s=0.5)
    assert not sup.brake_due(10**9)  # nothing stopped
    sup.react(KNEE, 'lost', wall_s=0.0, tick_ns=1_000_000_000)
    assert not sup.brake_due(1_499_000_000)
    assert sup.brake_due(1_500_000_000)
    sup.set_active(False)
    assert sup.braked and not sup.brake_due(2_000_000_000)
    assert log.lines[-1] == ('warning', 'master: slaves deactivated: damped brakes')


def test_lifecycle_requests_skip_the_lost_and_the_unreachable_slaves():
    sup, graph, log, _acts = supervisor()
    sup.watch.lost.add(KNEE)
    sup.set_active(False)
    assert graph.transitions == [(HIP, 'deactivate')]
    graph.unreachable.add(HIP)
    sup.set_active(True)
    assert graph.transitions == [(HIP, 'deactivate')] and not sup.braked
    assert log.lines[-1] == ('info', 'master: slaves activated')


def test_enable_is_refused_until_the_view_of_every_slave_is_settled():
    sup, graph, _log, _acts = supervisor()
    sup.poll(0.0)
    sup.react(KNEE, 'lost', wall_s=0.0, tick_ns=0)
    sup.watch.lost.add(KNEE)
    assert sup.enable(10.0) == f'slaves still lost: {[KNEE]}'
    sup.watch.lost.clear()
    sup.suspect[HIP] = 9.0
    assert sup.why_not_enable(10.0) == f'liveliness of {[HIP]} not settled yet'
    sup.suspect.clear()
    assert sup.why_not_enable(10.0) == ('the master has just resumed from a stall: its '
                                        'supervision is settling')  # no poll since 0 s
    polled(sup, 10.5, from_s=10.0)  # settled again 4 leases after it resumed
    graph.unreachable.add(KNEE)
    assert sup.why_not_enable(10.5) == f'lifecycle service of {[KNEE]} not reachable'
    graph.unreachable.clear()
    assert sup.lost_at_ns == 0
    assert sup.enable(10.5) == ''
    assert sup.lost_at_ns is None and not sup.braked
    assert graph.transitions == [(KNEE, 'activate'), (HIP, 'activate')]


@pytest.mark.parametrize('readers, seen, silent, why', [
    ([], True, False, "no set-point reader of right_knee_pitch_slave (readers: [])"),
    (['tool'], True, False,
     "no set-point reader of right_knee_pitch_slave (readers: ['tool'])"),
    (['_NODE_NAME_UNKNOWN_'], True, False, None),  # its node not associated yet: counts
    (['right_knee_pitch_slave'], False, False,
     'liveliness not seen yet (heartbeat writers: 1 matched, 2 in the graph)'),
    (['right_knee_pitch_slave'], True, True, 'liveliness lapsed'),
    (['right_knee_pitch_slave'], True, False, None),
])
def test_why_a_slave_is_not_up(readers, seen, silent, why):
    sup, graph, _log, _acts = supervisor(awaiting=True)
    graph.readers[KNEE] = readers
    sup.seen_alive = set(NAMES) if seen else {HIP}
    if not seen:
        graph.alive_now.discard(KNEE)
    if silent:
        sup.watch.changed(KNEE, False, 0.0)
    assert sup.not_up() == ({} if why is None else {KNEE: why})


def test_a_slave_alive_now_counts_as_seen_even_if_its_event_was_missed():
    sup, _graph, _log, _acts = supervisor(awaiting=True)
    assert sup.not_up() == {} and sup.seen_alive == set(NAMES)


def test_the_waiting_task_starts_once_every_slave_is_up_and_the_wait_is_said_now_and_then():
    sup, graph, log, _acts = supervisor(awaiting=True)
    graph.readers[KNEE] = []
    assert not sup.all_up(WAIT_LOG_PERIOD_S - 0.01) and log.lines == []
    assert not sup.all_up(WAIT_LOG_PERIOD_S)
    assert not sup.all_up(WAIT_LOG_PERIOD_S + 1.0)
    assert log.lines == [('info', f"master: waiting for slaves {[KNEE]} before the task: "
                                  f"{{'{KNEE}': 'no set-point reader of {NAMES[KNEE]} "
                                  "(readers: [])'}")]
    graph.readers[KNEE] = [NAMES[KNEE]]
    assert sup.all_up(5.0) and not sup.awaiting
    assert log.lines[-1] == ('info', 'master: every slave is up')


def test_a_name_claimed_twice_stops_the_motion_once_and_blocks_enable_while_it_lasts():
    sup, _graph, log, _acts = supervisor()
    assert sup.name_conflicts({'/master'}, tick_ns=2_000_000_000, wall_s=1.0)
    assert sup.lost_at_ns == 2_000_000_000 and log.lines[-1][0] == 'error'
    assert 'two nodes named /master started together' in log.lines[-1][1]
    assert not sup.name_conflicts({'/master'}, tick_ns=2_005_000_000, wall_s=1.5)  # the same
    assert sup.brake_due(2_500_000_000)
    assert 'two nodes still claim the name' in sup.enable(now_s=0.0)
    assert not sup.name_conflicts(set(), tick_ns=2_600_000_000, wall_s=2.0)  # over
    assert sup.enable(now_s=0.0) == '' and sup.lost_at_ns is None
