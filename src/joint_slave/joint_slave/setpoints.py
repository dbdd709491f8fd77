"""The set-points a slave keeps, and which one a servo tick uses (no rclpy here)."""
from __future__ import annotations

from lower_body_msgs_py.values import Setpoint

#: Set-points kept: the master's look-ahead and a lost one re-sent fit in it.
KEEP = 8


class SetpointBuffer:
    """The newest set-points received, sorted by stamp; a tick uses the newest one stamped at
    or before it.

    The master sends set-points ahead of time (its ``setpoint_lookahead``), and in lockstep
    the set-point reader is best effort: when one is lost the master sends it again after a
    newer one, so an older stamp is not stale as long as its interval is still to come.
    Stale is a set-point older than the newest kept whose interval is over (it expires at or
    before the last tick): nothing will use it. A late set-point that is the newest is kept
    (real time on a loaded machine: it is still the best the slave has). A stamp already kept
    is a re-send.

    The reference of its compiled twin, ``_fasttick.SetpointBuffer`` (the same API).
    """

    def __init__(self, keep: int = KEEP):
        self.keep = keep
        self.items: list[Setpoint] = []

    def __len__(self) -> int:
        return len(self.items)

    def offer(self, sp: Setpoint, last_tick_ns: int) -> bool:
        """File ``sp``; False if it is stale or already kept."""
        if self.is_stale(sp, last_tick_ns) or any(k.stamp_ns == sp.stamp_ns
                                                   for k in self.items):
            return False
        i = len(self.items)
        while i and self.items[i - 1].stamp_ns > sp.stamp_ns:
            i -= 1
        self.items.insert(i, sp)
        del self.items[:-self.keep]
        return True

    def is_stale(self, sp: Setpoint, last_tick_ns: int) -> bool:
        """``sp`` is older than the newest kept and its interval is over."""
        return (bool(self.items) and sp.stamp_ns < self.items[-1].stamp_ns
                and sp.expires_ns <= last_tick_ns)

    def drop_after(self, t_ns: int) -> None:
        """Forget the set-points stamped after ``t_ns``."""
        self.items = [sp for sp in self.items if sp.stamp_ns <= t_ns]

    def at(self, t_ns: int) -> Setpoint | None:
        """The set-point a tick at ``t_ns`` uses: the newest stamped at or before it."""
        for sp in reversed(self.items):
            if sp.stamp_ns <= t_ns:
                return sp
        return None
