"""The lockstep barrier: the sim advances only when every driven joint answered this step."""
from __future__ import annotations

import math

import numpy as np
from lower_body_sim import loop_state


class StepBarrier:
    """Collects the effort commands of the step at ``stamp_ns`` from the expected joints.

    Commands for another step are ignored (counted), so a late or duplicated answer can
    never be applied to the wrong step: this is what makes lockstep runs bit-identical.
    The reference of ``_simloop.StepBarrier``, on which the C effort gate and the C step
    work (:func:`make_step_barrier` builds the process's twin).
    """

    def __init__(self, joints: tuple[str, ...], all_joints: tuple[str, ...]):
        self._joints = tuple(joints)
        self._expected = set(joints)  # joints whose answer the step waits for
        self._slot = {name: all_joints.index(name) for name in joints}
        self._efforts = np.zeros(len(all_joints))
        self._have: set[str] = set()
        self._stamp_ns = 0
        self._ignored = 0

    joints = property(lambda self: self._joints, doc='the joints a step waits for')
    stamp_ns = property(lambda self: self._stamp_ns, doc="the open step's stamp")
    ignored = property(lambda self: self._ignored, doc='answers ignored')

    @property
    def expected(self) -> frozenset[str]:
        """The joints whose answer the step waits for."""
        return frozenset(self._expected)

    @property
    def have(self) -> frozenset[str]:
        """The joints that answered this step."""
        return frozenset(self._have)

    def open(self, stamp_ns: int) -> None:
        """Start collecting for the step at ``stamp_ns``."""
        self._stamp_ns = stamp_ns
        self._have.clear()
        self._efforts[:] = 0.0

    def offer(self, joint: str, stamp_ns: int, effort_nm: float) -> bool:
        """Record one answer; True when the step is complete."""
        if stamp_ns != self._stamp_ns or joint not in self._slot or joint in self._have:
            self._ignored += 1
            return False
        self._efforts[self._slot[joint]] = effort_nm
        self._have.add(joint)
        return self.complete

    def exclude(self, joint: str) -> bool:
        """Stop waiting for ``joint`` (its slave is lost); True if the step is now complete."""
        self._expected.discard(joint)
        return self.complete

    def include(self, joint: str) -> None:
        """Wait for ``joint`` again from the next step on (its slave is back)."""
        if joint in self._slot:
            self._expected.add(joint)

    @property
    def answered(self) -> int:
        """How many joints have answered this step."""
        return len(self._have)

    @property
    def complete(self) -> bool:
        """Every expected joint has answered."""
        return self._expected <= self._have

    @property
    def missing(self) -> tuple[str, ...]:
        """Expected joints that have not answered this step."""
        return tuple(j for j in self._joints if j in self._expected and j not in self._have)

    def efforts(self) -> np.ndarray:
        """Efforts for all joints (0 for joints nobody drives), in joint-table order."""
        return self._efforts.copy()


def make_step_barrier(joints: tuple[str, ...], all_joints: tuple[str, ...]):
    """A :class:`StepBarrier` of the process's twin (``loop_state``)."""
    if not loop_state.compiled():
        return StepBarrier(joints, all_joints)
    efforts = np.zeros(len(all_joints))  # the compiled barrier's, for its life
    return loop_state._simloop.StepBarrier(joints, all_joints, efforts, efforts.copy)


class ResendBackoff:
    """When to re-send a lockstep step that has not been fully answered.

    The servo loop reads the 1 kHz streams best effort (``qos.LOOP_READER``): a lost
    datagram is dropped, not repaired, so the lockstep repairs it itself by re-sending the
    step, which every slave and the master answer again identically. The first re-send
    comes ``first_s`` of wall time after the last progress (the step advancing, or a new
    answer to it), then at doubling intervals up to ``max_s`` while nothing arrives: on a
    lossy link every round brings answers and the interval stays short; a machine that is
    merely slow (starved, not lossy) gets a handful of re-sends per step, not a flood.

    A machine that is slow for a while waits longer before the first re-send: at least
    :attr:`GAP_FACTOR` times the longest recent gap between two progress events that ended
    without a re-send (a natural gap, the slaves merely slow; it is forgotten with time
    constant :attr:`MEMORY_S`). Each re-send makes every slave answer again, so re-sending
    at ``first_s`` while the slaves are starved for longer than that only adds work. Gaps
    that end after a re-send (a loss) do not count, so loss recovery stays at
    ``first_s``.
    """

    #: The first re-send waits at least this many times the longest recent natural gap.
    GAP_FACTOR = 2.0
    #: Time constant [s] over which a long natural gap is forgotten.
    MEMORY_S = 0.25

    def __init__(self, first_s: float, max_s: float, now_s: float):
        if not (0 < first_s <= max_s):
            raise ValueError(f'ResendBackoff: need 0 < first_s <= max_s, got {first_s}, '
                             f'{max_s}')
        self.first_s, self.max_s = first_s, max_s
        self.resent = 0
        self.reset(now_s)

    def reset(self, now_s: float) -> None:
        """Forget the gaps so far (the loop starts now: the wait before it is no gap)."""
        self.slow_gap_s = 0.0  # the longest recent natural gap, decaying
        self._last_s = now_s
        self._resent_since = True  # nothing to measure before the first progress
        self.progressed(now_s)

    def progressed(self, now_s: float) -> None:
        """The step advanced or got an answer at ``now_s``: the next re-send is ``first_s``
        away, or more while recent natural gaps were long."""
        # (called with every answer, ~5 times per step: comparisons, not max() and min())
        gap = now_s - self._last_s
        slow = self.slow_gap_s
        if gap > 0.0:  # the longest gap decays; a gap ending after a re-send does not count
            slow *= math.exp(-gap / self.MEMORY_S)
        if gap > slow and not self._resent_since:
            slow = gap
        self.slow_gap_s = slow
        self._last_s = now_s
        self._resent_since = False
        self._interval = first = self.first_s
        wait = self.GAP_FACTOR * slow  # within [first_s, max_s]
        if wait < first:
            wait = first
        elif wait > self.max_s:
            wait = self.max_s
        self._due_s = now_s + wait

    def since_progress_s(self, now_s: float) -> float:
        """Wall time since the last progress (or the reset)."""
        return now_s - self._last_s

    def due(self, now_s: float) -> bool:
        """True (once) when a re-send is due; the one after comes twice as late."""
        if now_s < self._due_s:
            return False
        self._interval = min(2.0 * self._interval, self.max_s)
        self._due_s = now_s + self._interval
        self.resent += 1
        self._resent_since = True
        return True
