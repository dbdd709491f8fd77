"""Each loop topic taken only from the writer that belongs there.

A :class:`SenderGuard` restricts some of a node's readers to the writers of named nodes:
each reader gets a writer set (:mod:`lower_body_runtime.writers`) that every take checks
per sample (in C on the compiled paths), and the guard fills it from the ROS graph: the
``endpoint_gid`` of every publisher of the topic whose node is one of the expected ones.

The graph is read when the reader is restricted, when a writer not allowed sends its first
sample (the writer set wakes the guard once per new writer), and on a timer: every
:data:`UNSETTLED_PERIOD_S` while a reader has no allowed writer yet or a foreign writer is
not yet named by the graph, else every :data:`SETTLED_PERIOD_S`. Never per sample.

Start-up rule: a sample is taken only once the graph names its writer as an expected
node's. Until then it is dropped (held to the graph check): at a lockstep start the sim
re-sends the step, so a dropped first sample costs a re-send, not the step; in real time
the next sample is taken. Discovery gives a writer's node with its endpoint (both come
through Fast DDS's discovery on one host), so this is rarely more than one sample.

A writer the graph names as another node's is foreign: reported at once, as an ERROR on
the node's ``/diagnostics`` status and one log line naming its GID (hex) and node; its
samples are dropped and counted. A writer the graph knows no node for (a participant that
is no ROS node, or one whose node the graph has not heard of yet) is reported the same way
once it has stayed unnamed for :data:`UNNAMED_GRACE_S`. Without authentication a GID can be
copied: this guards against mistakes and stray participants, not an attacker
(``docs/security.md``).
"""
from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field

from lower_body_runtime import params
from lower_body_runtime import writers as writer_sets
from rclpy.clock import Clock, ClockType

#: Graph look while a reader has no allowed writer or a foreign one is not yet named [s].
UNSETTLED_PERIOD_S = 0.05
#: Graph look otherwise (a writer replaced, gone) [s].
SETTLED_PERIOD_S = 1.0
#: How long a writer the graph names no node for is held before it is reported [s].
UNNAMED_GRACE_S = 1.0
#: The graph's node name of an endpoint whose node it does not know (rmw_dds_common).
_UNKNOWN = '_NODE_NAME_UNKNOWN_'


def expected_writer(node, name: str, default: str, what: str) -> str:
    """The parameter ``name`` naming the node whose writer alone ``what`` is taken from
    (empty: from any writer)."""
    return params.text(node, name, default,
                       f'{what}: taken only from this node\'s writer (empty: from any; '
                       'docs/supervision.md, "Who may publish").')


def full_name(namespace: str, name: str) -> str:
    return name if name.startswith('/') else f"{namespace.rstrip('/')}/{name}"


@dataclass
class _Reader:
    topic: str
    expected: frozenset[str]  # fully qualified node names
    writers: object  # writers.PyWriterSet or _writers.WriterSet
    known: bool = False  # the graph named an expected node's writer


@dataclass
class ForeignWriter:
    topic: str
    gid: bytes
    node: str | None  # fully qualified, None: the graph names none
    samples: int = 0

    def describe(self) -> str:
        who = self.node or 'no node in the graph'
        return f'{self.gid.hex()} ({who}) on {self.topic}: {self.samples} samples'


@dataclass
class SenderGuard:
    """The sender checks of one node's readers (see the module)."""

    node: object
    label: str = ''  # the node's log prefix ('sim', 'master', a joint)
    readers: list[_Reader] = field(default_factory=list)
    foreign: dict[tuple[str, bytes], ForeignWriter] = field(default_factory=dict)
    _first_seen: dict[tuple[str, bytes], float] = field(default_factory=dict)
    _names: dict[bytes, str] = field(default_factory=dict)

    def __post_init__(self):
        self._wake = self.node.create_guard_condition(self.refresh)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        # the fast look runs only while unsettled (cancelled otherwise: no wake-ups)
        self._fast = self.node.create_timer(UNSETTLED_PERIOD_S, self.refresh, clock=wall)
        self._slow = self.node.create_timer(SETTLED_PERIOD_S, self.refresh, clock=wall)

    def restrict(self, subscription, expected_nodes: Iterable[str]):
        """Take ``subscription``'s samples only from writers of ``expected_nodes`` (node
        names, in this node's namespace unless fully qualified); its writer set."""
        ns = self.node.get_namespace()
        ws = writer_sets.make_writer_set()
        writer_sets.set_wake(ws, self._wake)
        writer_sets.restrict(subscription, ws)
        self.readers.append(_Reader(subscription.topic_name,
                                    frozenset(full_name(ns, n) for n in expected_nodes), ws))
        self.refresh()
        return ws

    def close(self) -> None:
        """No more wake-ups (before the node's guard condition is destroyed)."""
        for r in self.readers:
            writer_sets.set_wake(r.writers, None)

    @property
    def settled(self) -> bool:
        return all(r.known for r in self.readers) and all(
            (r.topic, gid) in self.foreign for r in self.readers for gid, _ in r.writers.foreign())

    def refresh(self) -> None:
        """Read the graph: the allowed writers of every reader, then the foreign ones."""
        for r in self.readers:
            allowed = []
            for info in self.node.get_publishers_info_by_topic(r.topic):
                gid = bytes(info.endpoint_gid)[:writer_sets.GID_SIZE]
                if info.node_name == _UNKNOWN:
                    continue
                name = full_name(info.node_namespace, info.node_name)
                self._names[gid] = name
                if name in r.expected:
                    allowed.append(gid)
            r.writers.set_allowed(allowed[:writer_sets.MAX_ALLOWED])
            r.known = bool(allowed)
        self._classify()
        if self.settled:
            self._fast.cancel()
        elif self._fast.is_canceled():
            self._fast.reset()

    def _classify(self) -> None:
        now = time.monotonic()
        for r in self.readers:
            for gid, samples in r.writers.foreign():
                key = (r.topic, gid)
                seen = self.foreign.get(key)
                if seen is not None:
                    seen.samples = samples
                    continue
                name = self._names.get(gid)
                first = self._first_seen.setdefault(key, now)
                if name is None and now - first < UNNAMED_GRACE_S:
                    continue  # held to the graph check: it may be an expected writer
                self.foreign[key] = ForeignWriter(r.topic, gid, name, samples)
                expected = ', '.join(sorted(r.expected))
                self.node.get_logger().error(
                    f'{self.label}: foreign writer {gid.hex()} ({name or "no node in the graph"}) '
                    f'publishes on {r.topic}: its samples are ignored (only {expected} '
                    f'may publish there)')

    @property
    def error(self) -> bool:
        """A foreign writer was seen."""
        return bool(self.foreign)

    def values(self) -> dict[str, object]:
        """The key/values for the node's ``/diagnostics``."""
        self._classify()
        dropped = sum(r.writers.counts[1] for r in self.readers)
        foreign = (sum(w.samples for w in self.foreign.values())
                   + sum(r.writers.counts[2] for r in self.readers))
        # held: dropped before the graph named their writer (start-up), or not yet named
        return {'foreign_writers': '; '.join(w.describe() for w in self.foreign.values()),
                'foreign_samples': foreign, 'held_samples': dropped - foreign}
