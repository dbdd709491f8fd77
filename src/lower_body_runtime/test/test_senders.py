"""The sender guard's bookkeeping (``senders.py``) on a hand-made graph: who is allowed,
who is reported and when, what /diagnostics says. No DDS."""
from __future__ import annotations

from types import SimpleNamespace

import pytest
from lower_body_runtime import senders, writers

SIM, OTHER, UNNAMED = (bytes([k]) * 16 for k in (1, 2, 3))


class FakeNode:
    """What the guard asks of a node: the graph, a guard condition, timers, a logger."""

    def __init__(self):
        self.graph: dict[str, list] = {}
        self.errors: list[str] = []
        self.timers: list = []

    def get_namespace(self):
        return '/'

    def get_publishers_info_by_topic(self, topic):
        return self.graph.get(topic, [])

    def create_guard_condition(self, callback):
        return SimpleNamespace(trigger=callback, callback=callback)

    def create_timer(self, period, callback, clock=None):
        timer = SimpleNamespace(canceled=False, callback=callback, period=period)
        timer.cancel = lambda: setattr(timer, 'canceled', True)
        timer.reset = lambda: setattr(timer, 'canceled', False)
        timer.is_canceled = lambda: timer.canceled
        self.timers.append(timer)
        return timer

    def get_logger(self):
        return SimpleNamespace(error=self.errors.append)


def endpoint(gid: bytes, name: str, ns: str = '/'):
    return SimpleNamespace(endpoint_gid=list(gid), node_name=name, node_namespace=ns)


@pytest.fixture
def guarded(monkeypatch):
    monkeypatch.setattr(writers, 'make_writer_set', writers.PyWriterSet)
    node = FakeNode()
    guard = senders.SenderGuard(node, 'slave')
    sub = SimpleNamespace(topic_name='/joint_states')
    ws = guard.restrict(sub, ['lower_body_sim'])
    return node, guard, ws


def test_only_the_expected_nodes_writer_is_allowed_once_the_graph_names_it(guarded):
    node, guard, ws = guarded
    assert not ws.admit(SIM)  # start-up: not in the graph yet, held
    assert not guard.settled and not node.timers[0].canceled  # the fast look runs
    node.graph['/joint_states'] = [endpoint(SIM, 'lower_body_sim'), endpoint(OTHER, 'intruder')]
    guard.refresh()
    assert ws.allowed() == (SIM,) and ws.admit(SIM)
    assert guard.settled and node.timers[0].canceled and not guard.error
    assert guard.values() == {'foreign_writers': '', 'foreign_samples': 0, 'held_samples': 1}


def test_a_named_foreign_writer_is_reported_at_once_and_once(guarded):
    node, guard, ws = guarded
    node.graph['/joint_states'] = [endpoint(SIM, 'lower_body_sim'), endpoint(OTHER, 'intruder')]
    guard.refresh()
    for _ in range(5):
        ws.admit(OTHER)  # the first sample wakes the guard (its trigger is refresh)
    assert len(node.errors) == 1 and OTHER.hex() in node.errors[0]
    assert node.errors[0].startswith('slave: foreign writer') and '/intruder' in node.errors[0]
    values = guard.values()
    assert guard.error and values['foreign_samples'] == 5 and values['held_samples'] == 0
    assert f'{OTHER.hex()} (/intruder) on /joint_states: 5 samples' == values['foreign_writers']


def test_a_writer_the_graph_names_no_node_for_is_reported_after_the_grace(guarded, monkeypatch):
    node, guard, ws = guarded
    now = [100.0]
    monkeypatch.setattr(senders.time, 'monotonic', lambda: now[0])
    node.graph['/joint_states'] = [endpoint(SIM, 'lower_body_sim'),
                                   endpoint(UNNAMED, '_NODE_NAME_UNKNOWN_')]
    guard.refresh()
    ws.admit(UNNAMED)
    assert not node.errors and not guard.settled  # held to the graph check
    now[0] += senders.UNNAMED_GRACE_S
    guard.refresh()
    assert len(node.errors) == 1 and 'no node in the graph' in node.errors[0]
    assert guard.settled


def test_a_node_of_another_namespace_is_not_the_expected_one(guarded):
    node, guard, ws = guarded
    node.graph['/joint_states'] = [endpoint(OTHER, 'lower_body_sim', '/elsewhere')]
    guard.refresh()
    assert ws.allowed() == () and not ws.admit(OTHER)
    assert '/elsewhere/lower_body_sim' in node.errors[0]
