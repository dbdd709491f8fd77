"""A slave's ``/diagnostics`` status (no rclpy).

One status per joint, ``joint_slave: <joint>``: its message is the servo's mode; its level
OK while tracking, WARN while holding or braking, ERROR when the master or the sensor is
lost or the brake is latched. Every value is a string.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from lower_body_control.servo import ServoMode, ServoOutput


def slave_status(joint: str, out: ServoOutput | None, *, latched: bool, latched_reason: str,
                 ticks: int, rejected: int, saturated_ticks: int, master_lost: bool,
                 sensor_lost: bool, receive_thread_ticks: int,
                 last_rejection: str = '', senders: dict | None = None,
                 foreign_writers: bool = False) -> DiagnosticStatus:
    """The status of ``joint``'s slave after its last tick's output ``out`` (None before
    the first); ``senders``: the sender checks' values, ERROR once ``foreign_writers``."""
    mode = out.mode if out else ServoMode.HOLD
    level = DiagnosticStatus.OK if mode is ServoMode.TRACK else DiagnosticStatus.WARN
    if master_lost or sensor_lost or latched or foreign_writers:
        level = DiagnosticStatus.ERROR
    values = {
        'mode': mode.name, 'latched_reason': latched_reason, 'ticks': ticks,
        'rejected_inputs': rejected, 'last_rejection': last_rejection,
        'saturated_ticks': saturated_ticks,
        'master_lost': master_lost, 'sensor_lost': sensor_lost,
        'receive_thread_ticks': receive_thread_ticks,
        'error_rad': out.state.error_rad if out else 0.0,
        'current_a': out.state.current_a if out else 0.0,
        **(senders or {}),
    }
    return DiagnosticStatus(
        level=level, name=f'joint_slave: {joint}', hardware_id=joint, message=mode.name.lower(),
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
