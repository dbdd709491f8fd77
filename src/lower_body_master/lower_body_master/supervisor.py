"""Supervision of the slaves: which are up, lost or back, when to brake them and whether
they may be re-enabled (no rclpy: the ROS graph is read through a :class:`SlaveGraph`).

Each slave's heartbeat topic carries MANUAL_BY_TOPIC liveliness asserted from its control
loop. A lapse is acted on through :class:`~lower_body_runtime.supervision.LivelinessWatch`
(at once in real time, after a grace period in lockstep). A lapse seen while the master
itself was stalled may be its own: it is only suspect, and decided once the master runs
again. A lost slave stops the motion; ``brake_after_s`` of task time later every slave is
deactivated (its damped brakes); so does a node name that two nodes claimed together.
Times: ``now_s`` monotonic wall time, ``*_ns`` task time.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from lower_body_runtime.supervision import LivelinessWatch, StallMonitor

#: How often the master repeats why its task still waits for the slaves [s, wall time].
WAIT_LOG_PERIOD_S = 2.0
#: The node name rmw gives a reader whose node it has not associated yet.
UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'


class SlaveGraph(Protocol):
    """What the ROS graph says about each slave (:mod:`lower_body_master.slave_graph`)."""

    def alive(self, joint: str) -> bool:
        """Whether a writer of the slave's heartbeat is alive, read now."""

    def setpoint_readers(self, joint: str) -> list[str]:
        """Node names of the readers of the slave's set-point topic."""

    def heartbeat_writers(self, joint: str) -> tuple[int, int]:
        """Heartbeat writers matched by the master's reader, and in the graph."""

    def lifecycle_ready(self, joint: str) -> bool:
        """Whether the slave's lifecycle service is reachable."""

    def request_transition(self, joint: str, label: str) -> None:
        """Ask the slave for a lifecycle transition by label (asynchronous)."""


class SlaveSupervisor:
    """The master's view of its slaves, and what follows from it.

    ``act(joint, what)`` is called for every decision of the liveliness watch (``what``:
    'lost', 'back' or None); the master's reaction calls :meth:`react`. ``log`` is the
    node's logger (``info``/``warning``/``error``).
    """

    def __init__(self, slave_names: dict[str, str], lease_s: float, grace_s: float,
                 brake_after_s: float, awaiting: bool, now_s: float, graph: SlaveGraph,
                 log, act: Callable[[str, str | None], None]):
        self.slave_names = dict(slave_names)  # joint -> node name of its slave
        self.lease_s = lease_s
        self.brake_after_s = brake_after_s
        self.graph, self.log, self.act = graph, log, act
        self.watch = LivelinessWatch(self.slave_names, grace_s)
        self.stall = StallMonitor(gap_s=3 * lease_s, settle_s=4 * lease_s, now_s=now_s)
        self.suspect: dict[str, float] = {}  # lapses seen while the master was stalled
        self.seen_alive: set[str] = set()
        self.awaiting = awaiting  # the task waits until every slave is up
        self._next_wait_log_s = now_s + WAIT_LOG_PERIOD_S
        self.events: list[tuple[float, str, str]] = []  # (wall time, joint, what)
        self.lost_at_ns: int | None = None  # task time the motion was stopped at
        self.braked = False
        self.conflicts: set[str] = set()  # node names two nodes claimed together

    @property
    def lost(self) -> set[str]:
        """Slaves declared lost (the watch's own set)."""
        return self.watch.lost

    # --- liveliness ------------------------------------------------------------------------

    def on_liveliness(self, joint: str, alive: bool, now_s: float) -> None:
        """A liveliness change of ``joint``'s heartbeat (``alive``: a writer is alive)."""
        if alive:
            self.seen_alive.add(joint)
        if not alive and self.stall.stalled(now_s):
            # The master was not running (frozen, starved) or has just resumed: the lapse may
            # be its own. Decided by poll once it runs again, if the slave stays silent for
            # two more leases.
            self.suspect[joint] = now_s
            return
        if alive:
            self.suspect.pop(joint, None)
        self.act(joint, self.watch.changed(joint, alive, now_s))

    def poll(self, now_s: float) -> None:
        """The periodic check (wall-clock timer): re-read the slaves held lapsed, decide the
        suspect lapses, declare lost the slaves silent past the grace period."""
        self.stall.tick(now_s)
        # in case a 'back' event was lost (a lapsed, suspect or lost slave that is alive again)
        for joint in sorted(self.lost | set(self.suspect) | self.watch.silent):
            if self.graph.alive(joint):
                self.on_liveliness(joint, True, now_s)
        for joint, since in list(self.suspect.items()):
            if now_s - since > 2 * self.lease_s:
                del self.suspect[joint]
                self.act(joint, self.watch.changed(joint, False, now_s))
        for joint in self.watch.poll(now_s):
            self.act(joint, 'lost')

    def react(self, joint: str, what: str | None, wall_s: float, tick_ns: int) -> bool:
        """Record and log a slave declared lost or back (``what``) at the tick at
        ``tick_ns``; True if the motion must stop (every joint holds its desired position)."""
        if what and self.awaiting:  # no motion yet to stop: the start waits for it
            self.events.append((wall_s, joint, what))
            self.log.warning(f'master: slave {joint} {what} before the task started')
            return False
        if what == 'lost':
            self.events.append((wall_s, joint, 'lost'))
            self.log.error(f'master: slave {joint} lost: stopping the motion (hold, then brake '
                           f'after {self.brake_after_s} s)')
            if self.lost_at_ns is None:
                self.lost_at_ns = max(tick_ns, 0)
            return True
        if what == 'back':
            self.events.append((wall_s, joint, 'back'))
            self.log.info(f'master: slave {joint} is back (call enable to resume)')
        return False

    def name_conflicts(self, names, tick_ns: int, wall_s: float) -> bool:
        """The node names two nodes now claim together
        (:mod:`lower_body_runtime.duplicates`) at the tick at ``tick_ns``; True if the motion
        must stop (a name newly in conflict): the stack is not the one supervised, so it
        stops as for a lost slave, whether or not the task has started."""
        new = set(names) - self.conflicts
        self.conflicts = set(names)
        if not new:
            return False
        for name in sorted(new):
            self.events.append((wall_s, name, 'claimed twice'))
        self.log.error(f'master: two nodes named {", ".join(sorted(new))} started together: '
                       f'stopping the motion (hold, then brake after {self.brake_after_s} s)')
        if self.lost_at_ns is None:
            self.lost_at_ns = max(tick_ns, 0)
        return True

    # --- before the task -------------------------------------------------------------------

    def not_up(self) -> dict[str, str]:
        """Slaves not yet subscribed to their set-points or not yet seen alive, and why."""
        missing = {}
        for joint, name in self.slave_names.items():
            if joint not in self.seen_alive and self.graph.alive(joint):
                self.seen_alive.add(joint)  # its 'alive' event was missed (under load)
            readers = self.graph.setpoint_readers(joint)
            # A reader whose node rmw has not associated yet (its discovery info is late)
            # is named _NODE_NAME_UNKNOWN_; only the slave reads its set-points besides tools.
            if name not in readers and UNKNOWN_NODE_NAME not in readers:
                missing[joint] = f'no set-point reader of {name} (readers: {readers})'
            elif joint not in self.seen_alive:
                # Matched but never alive can be Fast DDS: it tracks MANUAL_BY_TOPIC
                # liveliness per participant, and a reader matched after its participant
                # holds the writer alive never gets "alive" (its alive_count stays one below
                # the truth, and a fresh reader does not help); the task then waits, safely,
                # saying so.
                matched, in_graph = self.graph.heartbeat_writers(joint)
                missing[joint] = (f'liveliness not seen yet (heartbeat writers: {matched} '
                                  f'matched, {in_graph} in the graph)')
            elif joint in self.watch.silent:
                missing[joint] = 'liveliness lapsed'
        return missing

    def all_up(self, now_s: float) -> bool:
        """Whether the waiting task may start now: every slave is up (then the wait is over),
        else False and, every ``WAIT_LOG_PERIOD_S``, the log says which are not and why."""
        missing = self.not_up()
        if missing:
            if now_s >= self._next_wait_log_s:
                self._next_wait_log_s = now_s + WAIT_LOG_PERIOD_S
                self.log.info(f'master: waiting for slaves {sorted(missing)} before the task: '
                              f'{missing}')
            return False
        self.awaiting = False
        self.log.info('master: every slave is up')
        return True

    # --- brakes and enable -----------------------------------------------------------------

    def brake_due(self, t_ns: int) -> bool:
        """Whether the slaves must be braked at the tick at ``t_ns``: the motion was stopped
        for a lost slave ``brake_after_s`` ago or more, and they are not braked yet."""
        return self.lost_at_ns is not None and not self.braked and \
            (t_ns - self.lost_at_ns) * 1e-9 >= self.brake_after_s

    def set_active(self, active: bool) -> None:
        """Lifecycle activate/deactivate every slave that is not lost and whose service is
        reachable (asynchronous); deactivated slaves latch their damped brakes."""
        # By label: a slave already in the target state answers success=False (rclpy raises
        # inside the service for an id the current state has no transition for).
        label = 'activate' if active else 'deactivate'
        for joint in self.slave_names:
            if joint in self.lost or not self.graph.lifecycle_ready(joint):
                continue
            self.graph.request_transition(joint, label)
        self.braked = not active
        if active:  # a slave already active refuses (rcl_lifecycle warns once for it): harmless
            self.log.info('master: slaves activated')
        else:
            self.log.warning('master: slaves deactivated: damped brakes')

    def why_not_enable(self, now_s: float) -> str:
        """Why the slaves cannot be re-enabled now ('' if they can): the master enables only
        on a settled view of every slave (none lost, none silent, no lapse still undecided,
        not itself just resumed from a stall, every lifecycle service reachable)."""
        if self.lost:
            return f'slaves still lost: {sorted(self.lost)}'
        if self.conflicts:
            return f'two nodes still claim the name of {sorted(self.conflicts)}'
        unsure = sorted(self.watch.silent | set(self.suspect))
        if unsure:
            return f'liveliness of {unsure} not settled yet'
        if self.stall.stalled(now_s):
            return 'the master has just resumed from a stall: its supervision is settling'
        unreachable = sorted(j for j in self.slave_names if not self.graph.lifecycle_ready(j))
        if unreachable:
            return f'lifecycle service of {unreachable} not reachable'
        return ''

    def enable(self, now_s: float) -> str:
        """Re-activate every slave and forget the stop if the view of them is settled: ''
        if done, else why not (:meth:`why_not_enable`)."""
        why = self.why_not_enable(now_s)
        if not why:
            self.set_active(True)
            self.lost_at_ns = None
        return why
