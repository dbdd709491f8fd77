"""The task tick: which joint states are task ticks, and the set-points each tick sends
(no rclpy).

The first joint state is a tick; then the first state at or after each period. At the
tick at ``t`` the master plans, from the state measured at ``t``, the set-points up to
``t + setpoint_lookahead`` periods (at the first tick every period from ``t`` on, later
only those not sent yet), so they reach the slaves before they are due. A state of the
last tick that comes again (the sim re-sends a step) re-sends every set-point still
covering that tick: one of them may have been lost.

After a gap in the stream the next tick is the first period of the first tick's grid after
the state, computed, not stepped period by period. A gap of more than
``max_catch_up_periods`` (the stream jumped) restarts the grid at the state instead: the
periods in between are past, no set-point for them could still be used (a slave takes the
newest set-point stamped at or before its reading), and the set-points of the state's tick
are planned from that state, as after any gap longer than the look-ahead.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from lower_body_control.gait import GaitTask
from lower_body_control.planner import Planner
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import Setpoint


def measured_state(msg, joints: Sequence[str] = ALL_JOINTS) -> tuple[np.ndarray, np.ndarray]:
    """Positions [rad] and velocities [rad/s] of every joint of the robot (``joints``, the
    paper's by default) from a joint state (``name``, ``position``, ``velocity``);
    InvalidInputError says why it is unusable."""
    if list(msg.name) != list(joints) or len(msg.position) != len(joints) \
            or len(msg.velocity) != len(joints):
        raise InvalidInputError('/joint_states does not carry every joint of the table')
    q, v = np.array(msg.position), np.array(msg.velocity)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise InvalidInputError('/joint_states with non-finite values')
    return q, v


class TaskTicker:
    """The ticks of ``planner`` on the joint-state stream.

    ``serializers[k](setpoint)`` gives the message of driven joint ``k`` and
    ``send(k, message)`` publishes it.
    """

    def __init__(self, planner: Planner, period_ns: int, lookahead: int,
                 serializers: Sequence[Callable[[Setpoint], bytes]],
                 send: Callable[[int, bytes], None], *, max_catch_up_periods: int):
        self.planner = planner
        self.period_ns = period_ns
        self.lookahead = lookahead
        self.max_catch_up_periods = max_catch_up_periods
        self.grid_restarts = 0  # jumps of the stream that restarted the tick grid
        self._serializers = list(serializers)
        self._send = send
        self.next_tick_ns: int | None = None
        self.last_tick_ns = -1
        self.next_plan_ns: int | None = None  # stamp of the next set-point not yet sent
        self._cached: list[tuple[int, list]] = []  # (stamp, messages) sent that cover the
        # last tick onward
        self.q: np.ndarray | None = None  # the last tick's state, every joint of the table
        self.v: np.ndarray | None = None
        self.ticks = 0
        self.pending_trajectory = None  # runs from the next tick's first new set-point
        self.pending_period_s: float | None = None  # gait period to blend to, from there

    def skips(self, t_ns: int | None) -> bool:
        """Whether a state stamped ``t_ns`` falls between ticks (neither the last tick's
        nor due): nothing to do for it."""
        return t_ns is not None and t_ns != self.last_tick_ns \
            and self.next_tick_ns is not None and t_ns < self.next_tick_ns

    def resend(self) -> None:
        """The last tick's state came again: send again what covers it."""
        for _stamp, batch in self._cached:
            for k, m in enumerate(batch):
                self._send(k, m)

    def take(self, t_ns: int, q: np.ndarray, v: np.ndarray) -> bool:
        """Keep the state measured for the tick at ``t_ns``; True at the first tick."""
        self.q, self.v = q, v
        if self.next_tick_ns is not None:
            return False
        self.next_tick_ns = t_ns
        return True

    def tick(self, t_ns: int) -> None:
        """Plan and send the set-points of the tick at ``t_ns`` from the state kept by
        :meth:`take`, applying the pending trajectory and gait period first."""
        period = self.period_ns
        horizon = t_ns + self.lookahead * period
        plan_ns = self._plan_start(t_ns)
        if self.pending_trajectory is not None:
            traj, self.pending_trajectory = self.pending_trajectory, None
            self.planner.run(traj, plan_ns, 'trajectory')
        if self.pending_period_s is not None and isinstance(self.planner.task, GaitTask):
            self.planner.task.set_period(self.planner.task_time_s(plan_ns),
                                         self.pending_period_s)
        self.pending_period_s = None
        self._cached = [(stamp, batch) for stamp, batch in self._cached
                        if stamp + period > t_ns]
        while plan_ns <= horizon:
            sps = self.planner.setpoints(plan_ns, self.q, self.v, measured_ns=t_ns)
            batch = [serialize(sp) for serialize, sp in zip(self._serializers, sps)]
            for k, m in enumerate(batch):
                self._send(k, m)
            self._cached.append((plan_ns, batch))
            plan_ns += period
        self.next_plan_ns = plan_ns
        self.last_tick_ns = t_ns
        self.ticks += 1
        self.next_tick_ns += period
        if self.next_tick_ns <= t_ns:  # the stream skipped ticks
            behind = (t_ns - self.next_tick_ns) // period + 1
            if behind > self.max_catch_up_periods:
                self.next_tick_ns = t_ns + period
                self.grid_restarts += 1
            else:
                self.next_tick_ns += behind * period

    def _plan_start(self, t_ns: int) -> int:
        """The stamp of the next set-point to send: the one after the last sent, or ``t_ns``
        if none was sent yet or the sent ones no longer reach ``t_ns`` (the state stream
        skipped ticks, real time)."""
        if self.next_plan_ns is None or self.next_plan_ns <= t_ns:
            return t_ns
        return self.next_plan_ns

    @property
    def next_change_ns(self) -> int:
        """The earliest stamp a new task, hold or turn can still take effect at (set-points
        before it are sent already)."""
        return self.last_tick_ns if self.next_plan_ns is None else self.next_plan_ns
