"""The master's ``/diagnostics`` status (no rclpy).

One status, ``lower_body_master``: its message is the task's name; its level ERROR while
a slave is lost, two nodes claim one name (``name_conflicts``) or a foreign writer sent it
joint states (``foreign_writers``), WARN while a slave's
lease has lapsed but it is not declared lost yet, OK otherwise. Every value is a string.
The refused inputs are counted by kind (:data:`~lower_body_master.rejections.KINDS`:
``rejected_<kind>``, and the last reason, ``last_rejected_<kind>``) and in all
(``rejected_inputs``); ``grid_restarts`` counts the jumps of the state stream that
restarted the tick grid.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lower_body_master.rejections import KINDS

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time
    from lower_body_control.planner import Planner
    from lower_body_master.rejections import Rejections

STATUS_NAME = 'lower_body_master'


def master_status(planner: Planner, *, ticks: int, rejections: Rejections,
                  grid_restarts: int, silent: set[str], lost: set[str], braked: bool,
                  conflicts: set[str] = frozenset(), senders: dict | None = None,
                  foreign_writers: bool = False) -> DiagnosticStatus:
    """The status of the master: ``silent`` are the slaves whose lease lapsed (lost or
    not), ``lost`` those declared lost, ``braked`` whether the slaves are deactivated,
    ``conflicts`` the node names two nodes claimed together, ``senders`` the sender
    checks' values (ERROR once ``foreign_writers``)."""
    lapsed = sorted(silent - lost)  # lease lapsed, not yet declared lost
    start = planner.task_start_ns if planner.task is not None else None
    values = {'task': planner.task_name, 'task_start_ns': start, 'ticks': ticks,
              'rejected_inputs': rejections.total}
    for kind in KINDS:
        values[f'rejected_{kind}'] = rejections.counts[kind]
        values[f'last_rejected_{kind}'] = rejections.last[kind]
    values.update({'grid_restarts': grid_restarts, 'silent_slaves': ','.join(lapsed),
                   'lost_slaves': ','.join(sorted(lost)), 'braked': braked,
                   'name_conflicts': ','.join(sorted(conflicts)), **(senders or {})})
    level = DiagnosticStatus.WARN if lapsed else DiagnosticStatus.OK
    return DiagnosticStatus(
        level=DiagnosticStatus.ERROR if lost or conflicts or foreign_writers else level,
        name=STATUS_NAME, message=planner.task_name,
        values=[KeyValue(key=k, value=str(x)) for k, x in values.items()])


def master_diagnostics(stamp: Time, status: DiagnosticStatus) -> DiagnosticArray:
    """The ``/diagnostics`` message carrying ``status``, stamped ``stamp``."""
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = stamp
    return arr
