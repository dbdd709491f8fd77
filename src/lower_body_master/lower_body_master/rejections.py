"""The inputs the master refused (no rclpy): how many of each kind, the last reason, and
when to say so in the log (at most once per ``log_period_s`` per kind, with the count)."""
from __future__ import annotations

#: The kinds of input the master refuses, as ``/diagnostics`` names them.
STATES = 'joint_states'         # a joint state it cannot read (malformed, missing joints, NaN)
FUTURE_STAMPS = 'future_stamps'  # a joint state stamped beyond the newest plausible time
TRAJECTORIES = 'trajectories'   # a trajectory on /lower_body/joint_trajectory
KINDS = (STATES, FUTURE_STAMPS, TRAJECTORIES)


class Rejections:
    """Counts and last reasons of the refused inputs, by kind (:data:`KINDS`)."""

    def __init__(self, log_period_s: float):
        self.log_period_s = log_period_s
        self.counts = dict.fromkeys(KINDS, 0)
        self.last = dict.fromkeys(KINDS, '')
        self._next_log_s = dict.fromkeys(KINDS, float('-inf'))

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def record(self, kind: str, reason: str, now_s: float) -> str | None:
        """Count one refused input of ``kind``; the log line if one is due at ``now_s``
        (monotonic), else None."""
        self.counts[kind] += 1
        self.last[kind] = reason
        if now_s < self._next_log_s[kind]:
            return None
        self._next_log_s[kind] = now_s + self.log_period_s
        return f'master: {reason} (rejected {kind} so far: {self.counts[kind]})'
