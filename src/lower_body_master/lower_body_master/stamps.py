"""Which joint-state stamps the master believes (no rclpy).

A state stamped beyond the newest time the stream can plausibly have reached is rejected
and counted; it changes nothing the master holds (no tick, no grid, no bound):

* lockstep: the sim steps only once the slaves answer, and a slave whose set-point is due
  waits for it, so the stream cannot pass the step in flight: the newest state accepted or
  the end of the set-points already sent (``horizon_ns``), whichever is later. Beyond that
  by more than ``tolerance_ns`` a state is rejected. Before the first state the step in
  flight is step 0: the sim starts there and waits for the master's reader.
* real time: the sim steps on a wall-clock timer, so its time cannot run ahead of the
  node's clock: a state may lie at most ``tolerance_ns`` beyond the first state accepted
  plus the steady time elapsed since it; the first state at most beyond the ROS clock
  (sim time counts from the sim's start, after the epoch).

A stream that really moved on while the master did not follow (a starved lockstep master
whose slaves went on braked; a lost history; a master started into a running lockstep
stack) would then be rejected for good. So
``confirm_states`` consecutive rejected states, each at or after the one before and within
the tolerance of it, with no believable state in between, are believed: the last one is
accepted and becomes the new reference. A single stray state, or any number of them
interleaved with the real stream, never gets there.
"""
from __future__ import annotations

from enum import Enum


class Verdict(Enum):
    """What :meth:`StampGate.check` decided."""

    ACCEPTED = 'accepted'
    FUTURE = 'future'        # beyond the newest plausible time: rejected
    CONFIRMED = 'confirmed'  # beyond it, but the stream confirmed it: accepted, re-anchored


class StampGate:
    """The plausibility check of one master's joint-state stamps (all times in ns)."""

    def __init__(self, lockstep: bool, tolerance_ns: int, confirm_states: int):
        self.lockstep = lockstep
        self.tolerance_ns = tolerance_ns
        self.confirm_states = confirm_states
        self.newest_ns: int | None = None  # the newest stamp accepted
        self.bound_ns = 0  # the newest plausible stamp at the last check
        self._anchor: tuple[int, int] | None = None  # real time: (stamp, steady) believed
        self._ahead: list[int] = []  # consecutive rejected stamps forming one stream

    def newest_plausible_ns(self, horizon_ns: int | None, steady_ns: int,
                            clock_ns: int) -> int:
        """The latest stamp believed now; ``horizon_ns`` the end of the set-points sent
        (None: none sent), ``steady_ns`` the node's steady clock, ``clock_ns`` its ROS
        clock."""
        if self.lockstep:
            in_flight = max(self.newest_ns or 0, horizon_ns or 0)  # step 0 before any
            return in_flight + self.tolerance_ns
        if self._anchor is None:
            return clock_ns + self.tolerance_ns
        stamp, since = self._anchor
        return stamp + (steady_ns - since) + self.tolerance_ns

    def check(self, t_ns: int, *, horizon_ns: int | None, steady_ns: int,
              clock_ns: int) -> Verdict:
        """Judge a state stamped ``t_ns`` (see :meth:`newest_plausible_ns`)."""
        self.bound_ns = self.newest_plausible_ns(horizon_ns, steady_ns, clock_ns)
        if t_ns <= self.bound_ns:
            self._ahead.clear()
            self._accept(t_ns, steady_ns, re_anchor=False)
            return Verdict.ACCEPTED
        ahead = self._ahead
        if ahead and not (ahead[-1] <= t_ns <= ahead[-1] + self.tolerance_ns):
            ahead.clear()  # not the same stream: start counting again
        ahead.append(t_ns)
        if len(ahead) < self.confirm_states:
            return Verdict.FUTURE
        ahead.clear()
        self._accept(t_ns, steady_ns, re_anchor=True)
        return Verdict.CONFIRMED

    def _accept(self, t_ns: int, steady_ns: int, re_anchor: bool) -> None:
        self.newest_ns = t_ns if re_anchor or self.newest_ns is None \
            else max(self.newest_ns, t_ns)
        if re_anchor or self._anchor is None:
            self._anchor = (t_ns, steady_ns)
