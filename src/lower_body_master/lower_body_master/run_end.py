"""When a run ends (no rclpy): its task done, or stopped by a lost slave (or by a node name
claimed twice).

A finished task is logged once. With ``exit_when_done`` the master then shuts down once the
task has been done for ``settle_s`` (exit code 0). A lost slave stops the motion instead,
and only an operator's enable resumes it: such a run, unattended, would hold for good, so
it ends too, once the slaves are braked and ``settle_s`` has passed (exit code 1). Without
``exit_when_done`` the stack holds the brakes until enable.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lower_body_control.planner import Planner
    from lower_body_master.supervisor import SlaveSupervisor


class RunEnd:
    """The end of one master's run; ``shutdown()`` ends the node's context, ``log`` is the
    node's logger."""

    def __init__(self, exit_when_done: bool, settle_s: float, brake_after_s: float, log,
                 shutdown: Callable[[], object]):
        self.exit_when_done = exit_when_done
        self.settle_s = settle_s
        self.brake_after_s = brake_after_s
        self.log = log
        self.shutdown = shutdown
        self.done_since_ns: int | None = None  # task time the task was first seen done
        self.exit_code = 0

    def restart(self) -> None:
        """A new task or trajectory: not done."""
        self.done_since_ns = None

    def check(self, t_ns: int, planner: Planner, slaves: SlaveSupervisor) -> None:
        """At the tick at ``t_ns``: log the task's end; end the run when it is due."""
        if self.stopped_by_fault(t_ns, slaves):
            return
        if planner.task_name in ('idle', 'hold') or not planner.task_done(t_ns):
            return
        if self.done_since_ns is None:
            self.done_since_ns = t_ns
            self.log.info(f'master: task {planner.task_name!r} finished at '
                          f'{t_ns * 1e-9:.3f} s')
        if self.exit_when_done and (t_ns - self.done_since_ns) * 1e-9 >= self.settle_s:
            self.log.info('master: done, shutting down')
            self.shutdown()

    def stopped_by_fault(self, t_ns: int, slaves: SlaveSupervisor) -> bool:
        """Whether the run, with ``exit_when_done``, is held by a lost slave and its brakes
        (then its task's end does not count); once braked and settled the run ends, with
        exit code 1."""
        if not (self.exit_when_done and slaves.braked and slaves.lost_at_ns is not None):
            return False
        if (t_ns - slaves.lost_at_ns) * 1e-9 < self.brake_after_s + self.settle_s:
            return True
        if self.exit_code == 0:
            self.exit_code = 1
            lost = ', '.join(sorted(slaves.lost)) or 'none now'
            cause = 'a lost slave' if not slaves.conflicts else \
                f'two nodes named {", ".join(sorted(slaves.conflicts))} started together'
            self.log.error(
                f'master: the task was stopped by {cause} (still lost: {lost}) and the '
                'slaves are braked; ending the run (exit_when_done), exit code 1')
            self.shutdown()
        return True
