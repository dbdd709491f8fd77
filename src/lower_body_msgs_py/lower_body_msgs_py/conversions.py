"""Standard ROS messages <-> the plain values of :mod:`.values`.

Every ``*_from_msg`` validates what it reads and raises :class:`InvalidInputError` with a
one-line reason, so nodes can reject bad input without a traceback.
"""
from __future__ import annotations

import math
from typing import Sequence

from builtin_interfaces.msg import Duration, Time
from lower_body_msgs_py.cdr import JointStateView, header_stamp_ns_from_cdr  # noqa: F401 (re-export)
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.rates import MAX_SETPOINT_VALIDITY_S
from lower_body_msgs_py.values import (
    SERVO_STATE_FIELDS,
    EffortCommand,
    JointReading,
    ServoState,
    Setpoint,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

NS_PER_S = 1_000_000_000
MAX_SETPOINT_VALIDITY_NS = round(MAX_SETPOINT_VALIDITY_S * NS_PER_S)


def time_msg(stamp_ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=stamp_ns // NS_PER_S, nanosec=stamp_ns % NS_PER_S)


def stamp_ns(t: Time | Duration) -> int:
    """Integer nanoseconds of a builtin_interfaces Time or Duration."""
    return t.sec * NS_PER_S + t.nanosec


def _finite(values: Sequence[float], what: str) -> None:
    for v in values:
        if not math.isfinite(v):
            raise InvalidInputError(f'{what} contains a non-finite value ({v})')


# --- /joint_states -------------------------------------------------------------------------

def joint_state_msg(stamp: int, names: Sequence[str], positions: Sequence[float],
                    velocities: Sequence[float], efforts: Sequence[float]) -> JointState:
    """sensor_msgs/JointState of all joints at ``stamp`` (ns)."""
    msg = JointState()
    msg.header.stamp = time_msg(stamp)
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    msg.effort = [float(v) for v in efforts]
    return msg


def readings_from_joint_state(msg: JointState) -> dict[str, JointReading]:
    """All joints of a JointState message, validated, keyed by name."""
    n = len(msg.name)
    if len(msg.position) != n or len(msg.velocity) != n:
        raise InvalidInputError(
            f'JointState has {n} names but {len(msg.position)} positions and '
            f'{len(msg.velocity)} velocities')
    efforts = msg.effort if len(msg.effort) == n else [0.0] * n
    t = stamp_ns(msg.header.stamp)
    return {name: JointReading(t, p, v, e)
            for name, p, v, e in zip(msg.name, msg.position, msg.velocity, efforts)}


# --- set-points ----------------------------------------------------------------------------

def setpoint_msg(joint: str, sp: Setpoint) -> JointTrajectory:
    """A one-joint, one-point JointTrajectory: stamp = start of validity,
    ``time_from_start`` = how long it is valid, ``effort`` = feed-forward (N·m)."""
    msg = JointTrajectory()
    msg.header.stamp = time_msg(sp.stamp_ns)
    msg.joint_names = [joint]
    point = JointTrajectoryPoint()
    point.positions = [sp.position_rad]
    point.velocities = [sp.velocity_rad_s]
    point.accelerations = [sp.acceleration_rad_s2]
    point.effort = [sp.feedforward_nm]
    point.time_from_start = Duration(sec=sp.valid_for_ns // NS_PER_S,
                                     nanosec=sp.valid_for_ns % NS_PER_S)
    msg.points = [point]
    return msg


def setpoint_from_msg(msg: JointTrajectory, joint: str) -> Setpoint:
    """Validate a set-point message meant for ``joint``."""
    if list(msg.joint_names) != [joint]:
        raise InvalidInputError(f'set-point names {list(msg.joint_names)}, expected [{joint!r}]')
    if len(msg.points) != 1:
        raise InvalidInputError(f'set-point has {len(msg.points)} points, expected 1')
    p = msg.points[0]
    if len(p.positions) != 1:
        raise InvalidInputError(f'set-point has {len(p.positions)} positions, expected 1')
    fields = []
    for what, seq in (('velocities', p.velocities), ('accelerations', p.accelerations),
                      ('effort', p.effort)):
        if len(seq) not in (0, 1):
            raise InvalidInputError(f'set-point has {len(seq)} {what}, expected 0 or 1')
        fields.append(seq[0] if len(seq) else 0.0)
    return setpoint_from_fields(stamp_ns(msg.header.stamp), (p.positions[0], *fields),
                                stamp_ns(p.time_from_start))


def setpoint_from_fields(stamp: int, values: Sequence[float], valid_for_ns: int) -> Setpoint:
    """The checks on a set-point's values (position, velocity, acceleration, feed-forward)
    and validity, shared by :func:`setpoint_from_msg` and the raw reader
    (:meth:`~lower_body_msgs_py.cdr.SetpointWriter.fields`)."""
    _finite(values, 'set-point')
    if valid_for_ns <= 0:
        raise InvalidInputError('set-point time_from_start (validity) must be > 0')
    if valid_for_ns > MAX_SETPOINT_VALIDITY_NS:
        raise InvalidInputError(f'set-point time_from_start (validity) {valid_for_ns * 1e-9:g} s '
                                f'is over the {MAX_SETPOINT_VALIDITY_S:g} s limit')
    return Setpoint(stamp, values[0], values[1], values[2], values[3], valid_for_ns)


# --- effort commands -----------------------------------------------------------------------

def effort_command_msg(joint: str, cmd: EffortCommand) -> JointState:
    """A one-joint JointState carrying only ``effort`` (link-side N·m)."""
    msg = JointState()
    msg.header.stamp = time_msg(cmd.stamp_ns)
    msg.name = [joint]
    msg.effort = [cmd.effort_nm]
    return msg


def effort_command_from_msg(msg: JointState, joint: str) -> EffortCommand:
    """Validate an effort command meant for ``joint``."""
    if list(msg.name) != [joint] or len(msg.effort) != 1:
        raise InvalidInputError(
            f'effort command for {list(msg.name)} with {len(msg.effort)} efforts, '
            f'expected [{joint!r}] with 1')
    _finite(msg.effort, 'effort command')
    return EffortCommand(stamp_ns(msg.header.stamp), msg.effort[0])


def effort_command_from_entry(entry, joint: str) -> EffortCommand:
    """:func:`effort_command_from_msg` for a :class:`~lower_body_msgs_py.cdr.JointEntry`
    read by a ``JointEntryReader(joint)`` (same checks, same messages)."""
    if entry.names != [joint] or entry.counts[2] != 1:
        raise InvalidInputError(
            f'effort command for {entry.names} with {entry.counts[2]} efforts, '
            f'expected [{joint!r}] with 1')
    if not math.isfinite(entry.effort):
        raise InvalidInputError(f'effort command contains a non-finite value ({entry.effort})')
    return EffortCommand(entry.stamp_ns, entry.effort)


# --- servo state ---------------------------------------------------------------------------

def _state_layout() -> list[MultiArrayDimension]:
    return [MultiArrayDimension(label=','.join(SERVO_STATE_FIELDS),
                                size=len(SERVO_STATE_FIELDS), stride=len(SERVO_STATE_FIELDS))]


_STATE_DIMS = None


def servo_state_msg(state: ServoState) -> Float64MultiArray:
    """Float64MultiArray whose layout label names the fields (:data:`SERVO_STATE_FIELDS`)."""
    global _STATE_DIMS
    if _STATE_DIMS is None:
        _STATE_DIMS = _state_layout()
    msg = Float64MultiArray()
    msg.layout.dim = _STATE_DIMS
    msg.data = list(state.as_tuple())
    return msg


def servo_state_from_msg(msg: Float64MultiArray) -> ServoState:
    """Validate and unpack a servo state report."""
    d = list(msg.data)
    if len(d) != len(SERVO_STATE_FIELDS):
        raise InvalidInputError(
            f'servo state has {len(d)} values, expected {len(SERVO_STATE_FIELDS)}')
    return ServoState(round(d[0] * NS_PER_S), d[1], d[2], d[3], d[4], d[5], d[6],
                      bool(d[7]), int(d[8]))
