"""A slave's nominal servo tick in C (``_fasttick.c``), the /joint_states callback.

What a slave does at 1 kHz is nearly always the same: read its joint's entry of a
/joint_states message of the layout it already knows, take the newest set-point, compute
the PPD torque (Eq. 26, 30) through the motor's limits (Eq. 21-24) in TRACK mode, publish
the effort. Seven processes share two cores, so each wake-up starts on cold caches and that
Python costs several times what it does warm. ``FastTick`` does exactly this in C, and
nothing else:

- The Python tick (``SlaveLoop.on_joint_states_raw`` and ``JointServo.update``) is the
  reference; the C code repeats its arithmetic operation by operation, in the same order,
  without FMA contraction, so the effort is bit-identical (test_fast_tick.py compares both
  on random and boundary inputs, and both in one stack).
- Any message that is not the nominal case goes to the Python callback before anything is
  changed: another layout, an older or re-sent step, no set-point, one due in lockstep (the
  wait), one stale enough to hold or brake, an absurd or over-speed reading, a non-finite
  value on the way, a latched or de-energised servo, a lost sensor or master, the first
  tick after a wait. Every safety behaviour therefore stays the Python code's.
- Where anyone listens to the servo state (the recorder), the C tick publishes it too, the
  bytes of ``Float64MultiArrayWriter.serialize(ServoState.as_tuple())`` (tested).
- The loop's state is one object, :func:`make_loop_state`'s: the compiled
  ``_fasttick.LoopState`` (with a ``_fasttick.SetpointBuffer``), the typed twin of
  ``loop_state.LoopState``, which the loop and its servo use as well. C reads its fields
  at each message and writes what the Python tick writes; it reads no Python attribute.
  Everything else is handed to it: the servo's constants, the message layouts (the
  /joint_states one each time the reader learns one), the publishers' handles.

``LOWER_BODY_ACCELERATION=python`` turns it off (the Python tick, with every other compiled
part); where the extension was not built the slave ticks in Python.
"""
from __future__ import annotations

import inspect
from operator import attrgetter

from joint_slave.loop_state import MAX_SETPOINT_LEAD_NS, MAX_STAMP_JUMP_NS, LoopState
from joint_slave.setpoints import KEEP, SetpointBuffer
from lower_body_control.servo import (
    SANE_POSITION_RAD,
    SANE_VELOCITY_RAD_S,
    JointServo,
    ServoMode,
    ServoOutput,
)
from lower_body_msgs_py.conversions import MAX_SETPOINT_VALIDITY_NS
from lower_body_msgs_py.values import EffortCommand, JointReading, ServoState, Setpoint
from lower_body_runtime import acceleration, writers
from lower_body_runtime.executor import RCLError, publisher_pointer

try:
    from joint_slave import _fasttick
    _fasttick.bind_writers(writers.api())
except ImportError:  # not built (no compiler): the Python tick
    _fasttick = None
else:
    class _FastTick(_fasttick.FastTick):
        """The C type with a signature: rclpy inspects a callback's to decide whether it
        takes the message info too (this one takes the message only)."""

        __signature__ = inspect.signature(lambda raw: None)

def available() -> bool:
    """The C tick is built and the process runs compiled (``acceleration``)."""
    return _fasttick is not None and acceleration.compiled()


#: A set-point's fields in the order ``_fasttick.SetpointBuffer`` keeps them.
setpoint_fields = attrgetter('stamp_ns', 'position_rad', 'velocity_rad_s',
                             'acceleration_rad_s2', 'feedforward_nm', 'valid_for_ns')


def make_loop_state(lockstep: bool, now: float, compiled: bool | None = None):
    """A slave's loop state: the compiled twin where the C tick runs (``compiled``: by
    default where it is :func:`available`), :class:`LoopState` otherwise."""
    if available() if compiled is None else compiled:
        setpoints = _fasttick.SetpointBuffer(KEEP, Setpoint, setpoint_fields)
        return _fasttick.LoopState(setpoints, lockstep, now)
    return LoopState(SetpointBuffer(KEEP), lockstep, now)


def constants(servo: JointServo) -> tuple[float, ...]:
    """The servo's constants in the order ``_fasttick.c`` reads them (its enum ``K_*``)."""
    c = servo.config
    a = c.actuator
    return tuple(float(x) for x in (
        servo._eta, servo._i_eff, servo._b_eff, servo._q_min, servo._q_max, servo._v_max,
        c.max_acceleration_rad_s2, a.peak_torque_nm, c.use_feedforward, c.gains.kp,
        c.gains.kd, c.hold_timeout_s, c.brake_timeout_s, a.torque_constant_nm_a,
        a.armature_resistance_ohm, a.current_limit_a, a.voltage_limit_v, a.back_emf_v_s_rad,
        a.gear_ratio, SANE_POSITION_RAD, SANE_VELOCITY_RAD_S, MAX_STAMP_JUMP_NS,
        MAX_SETPOINT_LEAD_NS, MAX_SETPOINT_VALIDITY_NS))


def _track_output(t: int, q: float, v: float, effort: float, error: float, current: float,
                  voltage: float, saturated: int) -> ServoOutput:
    """The ``ServoOutput`` the Python tick leaves in ``_last_output`` for TRACK."""
    state = ServoState(t, q, v, effort, error, current, voltage, bool(saturated),
                       int(ServoMode.TRACK))
    return ServoOutput(EffortCommand(t, effort), state, ServoMode.TRACK)


class _Fallback:
    """The loop's Python callback, for the C tick to hand a message to; tells the C tick
    each layout the loop's reader learns there."""

    def __init__(self, callback, reader):
        self.callback, self.reader = callback, reader
        self.tick = None
        self._learned = reader.learned

    def __call__(self, raw) -> None:
        self.callback(raw)
        if self.reader.learned != self._learned:
            self._learned = self.reader.learned
            self.tick.set_layout(self.reader.layout())


def make_fast_tick(loop, effort_publisher, state_publisher):
    """The compiled /joint_states callback for ``loop`` (a ``SlaveLoop`` whose state is the
    compiled :func:`make_loop_state`), handing every other case to the loop's Python
    callback; that callback itself where the C tick is not available."""
    fallback = loop.on_joint_states_raw
    if not (available() and isinstance(loop.state, _fasttick.LoopState)):
        return fallback
    writer = loop.effort_cdr  # the effort command: one joint, one effort value
    stamp_at = writer._stamp_at
    if writer.lengths != (0, 0, 1):
        return fallback
    value_at = writer.value_offsets[2]
    template = writer.serialize(0, effort=(0.0,))
    handoff = _Fallback(fallback, loop.joint_states_reader)
    tick = _FastTick(loop.state, handoff, constants(loop.servo), JointReading, _track_output,
                     RCLError, template, stamp_at, value_at,
                     lambda: publisher_pointer(effort_publisher),
                     lambda: publisher_pointer(state_publisher), loop.setpoint_layout.layout())
    handoff.tick = tick
    tick.set_layout(loop.joint_states_reader.layout())
    state_cdr = loop.state_cdr  # the servo state, for its listeners (the recorder)
    tick.set_state_template(state_cdr._template, state_cdr._data_at)
    loop.compiled_tick = tick
    return tick


def receive_thread_available(tick) -> bool:
    """``tick`` is the C tick (which then runs in the receive thread)."""
    return _fasttick is not None and isinstance(tick, _fasttick.FastTick)


class ReceiveThreadTick:
    """The C tick run in Fast DDS's receive thread, for :class:`LeanExecutor`'s
    ``receive_thread_ticks`` protocol.

    A slave's Python thread woke once per step only to take the /joint_states message and
    call the C tick, a wake-up costing several times what the Fast DDS receive thread,
    which had already received the message, spends on it. Attached, the C tick is rmw's
    on-new-message callback of the reader: it takes every message there and ticks it
    without the GIL, on a copy of the loop state (``resume()`` reads it, as the GIL-held
    C tick reads it at every message). A message that is not the nominal tick (the same
    cases as there) is kept for Python, disarms the receive thread and wakes the executor
    through a guard condition;
    ``_hand_over`` then runs the node's usual callback on it. The executor pauses the
    receive thread before it runs any callback of the node (the ticks taken there are
    written to the loop state first, so every Python callback sees the real state) and
    resumes it before it waits again.

    The set-points are taken there too: one of the master's layout with values Python
    accepts is filed into that copy as ``SetpointBuffer.offer`` files it (a re-sent stamp
    ignored), and written to the loop state's set-points at the pause. Any other set-point
    (another layout, a value Python rejects, a stale one), and every set-point while
    disarmed, is queued for Python in arrival order and wakes the executor; ``_hand_over``
    runs the node's set-point callback on each, then its tick callback on a kept
    /joint_states (the set-points first: the tick then has them), so that no set-point
    wakes the executor only to be filed.
    """

    def __init__(self, node, tick, subscription, setpoint_subscription, on_setpoint):
        self.tick = tick
        self._on_setpoint = on_setpoint  # the loop's Python set-point callback (bytes)
        #: The readers taken from in the receive thread (the executor leaves them alone).
        self.subscriptions = (subscription, setpoint_subscription)
        self._guard = node.create_guard_condition(self._hand_over)

    def attach(self) -> bool:
        """Register the tick as the readers' callback (False where rmw cannot)."""
        if self.tick.attached:
            return True
        states, setpoints = self.subscriptions
        allowed = (writers.writers_of(states), writers.writers_of(setpoints))
        if any(w is not None and not writers.is_compiled(w) for w in allowed):
            return False  # the Python twin: the executor takes and checks
        return self.tick.attach(states.handle.pointer, self._guard.handle.pointer,
                                setpoints.handle.pointer, *allowed)

    def detach(self, deliver: bool = True) -> None:
        """Unregister it (waits for a callback under way); the ticks and set-points it took
        are the node's, and messages it kept for Python are handed over (``deliver``; not
        when the node is being destroyed)."""
        if self.tick.attached:
            self.tick.detach()
            self.tick.pause()
        if deliver:
            self._hand_over()
        else:
            self.tick.take_setpoints()
            self.tick.take_handoff()

    def pause(self) -> None:
        self.tick.pause()

    def resume(self) -> None:
        self.tick.resume()

    def _hand_over(self) -> None:
        for raw in self.tick.take_setpoints():
            self._on_setpoint(raw)
        raw = self.tick.take_handoff()
        if raw is not None:
            self.tick(raw)
