"""One node per name: a node that finds its name already taken refuses to start.

Every node started through :func:`lower_body_runtime.node_process.run_node` announces its
start on :data:`CLAIMS_TOPIC` (latched, so a node started later hears every node already
running): its fully qualified name, the wall-clock time its process began, and an id drawn
at random. Each node hears every claim and judges those of its own name
(:func:`judge`):

* the other started more than :data:`TOGETHER_S` earlier: this node is the newcomer; it
  refuses to start, says why in one line and exits with :data:`EXIT_CODE`;
* the other started more than :data:`TOGETHER_S` later: the other is the newcomer and
  refuses; this node says so and carries on;
* otherwise they started together and neither is clearly the stack's: both stay up, each
  reports ERROR on ``/diagnostics`` until only one of them is left, and every node that
  wants to (the master) is told the names in conflict (``on_name_conflicts``) to stop the
  motion. Both sides see the same two stamps, so they reach the same verdict.

Nothing waits for any of this: the claims arrive while the node runs, as discovery goes.
A node announces :data:`ANNOUNCE_AFTER_S` after it is built, or as soon as the ROS graph
shows another node of its name, whichever comes first: a stack started together keeps its
claim endpoints out of its loop topics' discovery.

On one host the claim is also a lock (:class:`HostNameLock`: a file per ROS domain and node
name, locked with ``flock``, which the kernel releases when the process dies, killed or
not). A node that finds the lock of its name held refuses at once, as the newcomer, without
waiting for DDS discovery, whose first exchange of endpoints can take Fast DDS's built-in
heartbeat period (1 s) or two when its first messages cross. Across hosts the claims on
the topic decide.

For the first :data:`GRAPH_CHECK_S` the node also looks at the ROS graph for a node of its
name that announced nothing (not started through ``run_node``, or killed and not yet
expired from the graph) and warns about it; such a node is not proof of a live rival, so
nothing refuses.

The rule is pure (:class:`Claims`, :func:`judge`); :class:`DuplicateGuard` wires it to a
node.
"""
from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import tempfile
import time
import uuid
from dataclasses import asdict, dataclass
from enum import Enum
from typing import Protocol

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lower_body_msgs_py import topics
from lower_body_runtime import qos
from rclpy.clock import Clock, ClockType
from std_msgs.msg import String

#: Where every node announces its start (std_msgs/String, a JSON object: :class:`Claim`).
CLAIMS_TOPIC = '/lower_body/node_starts'
#: Two nodes of one name whose starts lie at most this far apart [s, wall clock] started
#: together: neither is clearly the older one. Well below a node's own start-up (its
#: imports and construction take several tenths of a second), so a node started after
#: another one announced is always the newcomer; the hosts' clocks must agree better.
TOGETHER_S = 0.05
#: How long after its construction a node announces its start and starts hearing the
#: others' [s], unless the graph shows a node of its name earlier: after the stack's own
#: topics had their start to be discovered.
ANNOUNCE_AFTER_S = 1.0
#: How long after its start a node looks at the graph for an unannounced node of its
#: name [s], and how often (also how soon it sees a rival of its name before it announces).
GRAPH_CHECK_S = 2.0
GRAPH_CHECK_PERIOD_S = 0.05
#: The variable that moves the host's name locks (default: the temporary directory's
#: ``lower_body_node_names``, one directory per ROS domain).
LOCK_DIR_ENV = 'LOWER_BODY_NAME_LOCK_DIR'
#: How often a node in conflict reports it on /diagnostics and re-reads the graph [s].
CONFLICT_PERIOD_S = 0.5
#: The exit code of a node that refused to start because its name was taken.
EXIT_CODE = 3
#: The node name rmw gives an endpoint whose node it has not associated yet.
UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'


@dataclass(frozen=True)
class Claim:
    """One node's announcement: its fully qualified name, the wall-clock time [ns] its
    process began, a random id, and where it runs."""

    node: str
    start_ns: int
    id: str
    pid: int
    host: str

    @classmethod
    def new(cls, node: str, start_ns: int) -> Claim:
        return cls(node, start_ns, uuid.uuid4().hex, os.getpid(), socket.gethostname())

    def encode(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def decode(cls, text: str) -> Claim | None:
        """The claim ``text`` carries, or None if it is not one."""
        try:
            d = json.loads(text)
            claim = cls(str(d['node']), int(d['start_ns']), str(d['id']), int(d['pid']),
                        str(d['host']))
        except (ValueError, TypeError, KeyError):
            return None
        return claim

    def where(self) -> str:
        return f'pid {self.pid} on {self.host}'


class Verdict(Enum):
    """What a claim of our own name means for us."""

    REFUSE = 'refuse'      # the other is clearly older: we are the newcomer
    KEEP = 'keep'          # the other is clearly younger: it is the newcomer
    TOGETHER = 'together'  # neither is clearly older


def judge(own: Claim, other: Claim, together_ns: int) -> Verdict:
    """The verdict on ``other``, a claim of ``own``'s name (see the module's rule)."""
    dt = other.start_ns - own.start_ns
    if abs(dt) <= together_ns:
        return Verdict.TOGETHER
    return Verdict.KEEP if dt > 0 else Verdict.REFUSE


class HostNameLock:
    """The host-wide lock of one node name on one ROS domain: a file holding the claim of
    the node that has it, locked with ``flock`` (per open file, so two nodes of one name in
    one process exclude each other too; released by the kernel when the process ends).
    "Host" is the network namespace: nodes in two namespaces are on two hosts for DDS.

    :meth:`take` returns None once the lock is ours, else the holder's claim (an unreadable
    one as a claim of unknown start). A directory that cannot be written leaves the name
    unlocked (:attr:`path` None): the claims on the topic still decide.
    """

    def __init__(self, domain_id: int, node: str, directory: str | None = None):
        root = directory or os.environ.get(LOCK_DIR_ENV) or os.path.join(
            tempfile.gettempdir(), 'lower_body_node_names')
        self.path: str | None = os.path.join(root, f'domain_{domain_id}', _network_namespace(),
                                             node.strip('/').replace('/', '%') + '.lock')
        self._fd: int | None = None

    def take(self, own: Claim) -> Claim | None:
        try:
            os.makedirs(os.path.dirname(self.path), mode=0o777, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            self.path = None
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = Claim.decode(os.read(fd, 4096).decode(errors='replace'))
            os.close(fd)
            return holder or Claim(own.node, 0, '', 0, 'this host')
        os.ftruncate(fd, 0)
        os.write(fd, own.encode().encode())
        self._fd = fd
        return None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the last descriptor releases the lock
            self._fd = None


def _network_namespace() -> str:
    try:
        return f'netns_{os.stat("/proc/self/ns/net").st_ino}'
    except OSError:
        return 'netns'


class NameGraph(Protocol):
    """What the ROS graph says about a node name (fully qualified)."""

    def nodes_named(self, node: str) -> int:
        """Nodes of that name in the graph (ours included)."""

    def claimers(self, node: str) -> int:
        """Writers of :data:`CLAIMS_TOPIC` that may be that node's (ours included)."""


class Claims:
    """Every claim heard, by name, and the names two nodes claimed together."""

    def __init__(self, own: Claim, together_ns: int):
        self.own = own
        self.together_ns = together_ns
        self.heard_of: dict[str, dict[str, Claim]] = {}  # name -> id -> claim (not ours)
        self.conflicts: dict[str, tuple[Claim, Claim]] = {}  # name -> the two together

    def hear(self, claim: Claim) -> Verdict | None:
        """Record ``claim``; the verdict on it if it claims our name (None: another name,
        our own claim, or heard before)."""
        if claim.id == self.own.id:
            return None
        named = self.heard_of.setdefault(claim.node, {})
        if claim.id in named:
            return None
        rivals = [self.own] if claim.node == self.own.node else []
        for other in [*rivals, *named.values()]:
            if judge(other, claim, self.together_ns) is Verdict.TOGETHER:
                self.conflicts.setdefault(claim.node, (other, claim))
        named[claim.id] = claim
        return judge(self.own, claim, self.together_ns) if rivals else None

    def settle(self, graph: NameGraph) -> list[str]:
        """The names whose conflict is over (the graph holds at most one writer of claims
        that may be theirs): forgotten, with the claims heard of them."""
        over = sorted(n for n in self.conflicts if graph.claimers(n) <= 1)
        for name in over:
            del self.conflicts[name]
            self.heard_of.pop(name, None)
        return over

    def unannounced(self, graph: NameGraph) -> int:
        """Nodes of our name in the graph that announced nothing we heard."""
        others = graph.nodes_named(self.own.node) - 1
        return max(others - len(self.heard_of.get(self.own.node, {})), 0)


def fully_qualified(name: str, namespace: str) -> str:
    return f'{namespace.rstrip("/")}/{name}'


class RosNameGraph:
    """:class:`NameGraph` read from a node's view of the ROS graph."""

    def __init__(self, node):
        self.node = node

    def nodes_named(self, node: str) -> int:
        return sum(fully_qualified(n, ns) == node
                   for n, ns in self.node.get_node_names_and_namespaces())

    def claimers(self, node: str) -> int:
        # An endpoint whose node rmw has not associated yet may be that node's: counted.
        return sum(fully_qualified(e.node_name, e.node_namespace) == node
                   or e.node_name == UNKNOWN_NODE_NAME
                   for e in self.node.get_publishers_info_by_topic(CLAIMS_TOPIC))


class DuplicateGuard:
    """Announces ``node``'s start (``start_ns``, wall clock) and acts on what the claims
    say; ``prog`` names the process in its messages. ``exit_code`` is :data:`EXIT_CODE`
    once the node refused to start (and its context is shut down), else 0. ``host_lock``
    False leaves out the host's name lock (a test's stand-in for nodes on two hosts)."""

    def __init__(self, prog: str, node, start_ns: int, host_lock: bool = True):
        self.prog, self.node = prog, node
        self.claims = Claims(Claim.new(node.get_fully_qualified_name(), start_ns),
                             round(TOGETHER_S * 1e9))
        self.graph = RosNameGraph(node)
        self.exit_code = 0
        self._diag_pub = None  # created at the first conflict
        self._notify = getattr(node, 'on_name_conflicts', None)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._started_s = time.monotonic()
        self._conflict_timer = None
        self._pub = None
        self.lock = HostNameLock(node.context.get_domain_id(), self.own.node) if host_lock \
            else None
        holder = self.lock.take(self.own) if self.lock is not None else None
        if holder is not None:
            self._refuse(holder)
            return
        # The claims' endpoints a moment after the start: the stack's own topics are
        # discovered first (their matching is what a lockstep start waits for).
        self._announce_timer = node.create_timer(ANNOUNCE_AFTER_S, self._announce,
                                                 clock=self._steady)
        self._graph_timer = node.create_timer(GRAPH_CHECK_PERIOD_S, self._check_graph,
                                              clock=self._steady)

    def close(self) -> None:
        """Release the host's lock of the name (a process's end releases it too)."""
        if self.lock is not None:
            self.lock.release()

    def _announce(self) -> None:
        self._announce_timer.cancel()
        if self._pub is not None or self.exit_code:
            return
        self._pub = self.node.create_publisher(String, CLAIMS_TOPIC, qos.NAME_CLAIM_WRITER)
        self._pub.publish(String(data=self.claims.own.encode()))
        self.node.create_subscription(String, CLAIMS_TOPIC, self._on_claim,
                                      qos.NAME_CLAIM_READER)

    @property
    def own(self) -> Claim:
        return self.claims.own

    def _log(self):
        return self.node.get_logger()

    def _on_claim(self, msg) -> None:
        claim = Claim.decode(msg.data)
        if claim is None or self.exit_code:
            return
        before = set(self.claims.conflicts)
        verdict = self.claims.hear(claim)
        if verdict is Verdict.REFUSE:
            self._refuse(claim)
            return
        if verdict is Verdict.KEEP:
            self._log().warning(
                f'{self.prog}: a second node named {self.own.node} started '
                f'{(claim.start_ns - self.own.start_ns) * 1e-9:.1f} s after this one '
                f'({claim.where()}): it must refuse to start')
        if set(self.claims.conflicts) != before:
            self._on_conflicts_changed()

    def _refuse(self, older: Claim) -> None:
        since = (f', started {(self.own.start_ns - older.start_ns) * 1e-9:.1f} s earlier'
                 if older.start_ns else '')
        print(f'{self.prog}: another node named {self.own.node} is already running '
              f'({older.where()}{since}): this one refuses to start (exit code {EXIT_CODE}; '
              f'{time.monotonic() - self._started_s:.2f} s after it was built)',
              file=sys.stderr, flush=True)
        self.exit_code = EXIT_CODE
        self.node.context.try_shutdown()

    def _check_graph(self) -> None:
        """Before the announcement: a node of our name in the graph makes it now. After
        GRAPH_CHECK_S: a node of our name in the graph that announced nothing."""
        if self.exit_code:
            self._graph_timer.cancel()
            return
        if time.monotonic() - self._started_s < GRAPH_CHECK_S:
            if self._pub is None and self.graph.nodes_named(self.own.node) > 1:
                self._announce()
            return
        self._graph_timer.cancel()
        unannounced = self.claims.unannounced(self.graph)
        if unannounced:
            self._log().warning(
                f'{self.prog}: {unannounced} other node(s) named {self.own.node} in the ROS '
                'graph announced no start (not started as a node of this stack, or killed '
                'and not yet expired from the graph): not refused; see `node list`')

    def _on_conflicts_changed(self) -> None:
        names = set(self.claims.conflicts)
        if self.own.node in names:
            a, b = self.claims.conflicts[self.own.node]
            other = b if a.id == self.own.id else a
            self._log().error(
                f'{self.prog}: {self.own.node} and a second node of that name '
                f'({other.where()}) started together (within {TOGETHER_S:g} s): neither is '
                'clearly the stack\'s; stop one of them')
        if names and self._conflict_timer is None:
            self._conflict_timer = self.node.create_timer(
                CONFLICT_PERIOD_S, self._on_conflict_timer, clock=self._steady)
        elif names and self._conflict_timer.is_canceled():
            self._conflict_timer.reset()
        self._report()
        if self._notify is not None:
            self._notify(frozenset(names))

    def _on_conflict_timer(self) -> None:
        over = self.claims.settle(self.graph)
        if over:
            self._log().info(f'{self.prog}: only one node named {", ".join(over)} is left')
            if not self.claims.conflicts:
                self._conflict_timer.cancel()
            self._on_conflicts_changed()
            return
        self._report()

    def _report(self) -> None:
        """Our own name's status on /diagnostics while (and after) it is in conflict."""
        if self._diag_pub is None:
            if self.own.node not in self.claims.conflicts:
                return
            self._diag_pub = self.node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                                        qos.DIAGNOSTICS)
        status = DiagnosticStatus(name=f'node name {self.own.node}', hardware_id=self.own.host,
                                  level=DiagnosticStatus.OK, message='unique')
        pair = self.claims.conflicts.get(self.own.node)
        if pair:
            other = pair[1] if pair[0].id == self.own.id else pair[0]
            status.level = DiagnosticStatus.ERROR
            status.message = (f'a second {self.own.node} ({other.where()}) started together '
                              'with this one: stop one of them')
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self._diag_pub.publish(arr)
