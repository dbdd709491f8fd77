"""A slave's control loop, free of ROS: /joint_states and set-points in, effort commands out.

:class:`SlaveLoop` is the Python tick, the reference of the compiled one (``fast_tick``),
and every case that one hands over: the stamp checks, the lockstep wait for the master's
set-point, the servo (``lower_body_control.servo``), its watchdogs. The node
(``node.py``) moves messages and timers to it; what the loop remembers between messages is
its :attr:`state` (``loop_state``), the object the compiled tick reads too.

In lockstep the loop answers every sim step exactly once, after the set-point that step
needs has arrived; in real time it ticks each reading with the newest set-point.
"""
from __future__ import annotations

import time
from typing import Callable

from joint_slave.config import SlaveSettings
from joint_slave.loop_state import MAX_SETPOINT_LEAD_NS, MAX_STAMP_JUMP_NS
from lower_body_control.servo import JointServo
from lower_body_msgs_py.cdr import (
    Float64MultiArrayWriter,
    JointEntryReader,
    JointStateWriter,
    SetpointWriter,
)
from lower_body_msgs_py.conversions import setpoint_from_fields, setpoint_from_msg
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.rates import MAX_SETPOINT_LEAD_S, MAX_STAMP_JUMP_S
from lower_body_msgs_py.values import SERVO_STATE_FIELDS, JointReading, Setpoint


class SlaveLoop:
    """One joint's loop: call :meth:`on_joint_states_raw` and :meth:`on_setpoint_raw` with
    the messages, :meth:`watch` periodically.

    ``publish_effort`` and ``publish_state`` send serialized bytes; ``wait_for_setpoints``
    (True/False) says whether the set-point reader should wake the executor (a lockstep
    tick waits for one); ``on_latched`` is called when the servo latched its brake;
    ``log`` is a logger (``info``, ``warning``, ``error``); ``decode_setpoint`` decodes a
    set-point message of another layout in full (rclpy's deserializer, in the node).
    """

    def __init__(self, settings: SlaveSettings, state, *,
                 publish_effort: Callable[[bytes], None], publish_state: Callable[[bytes], None],
                 wait_for_setpoints: Callable[[bool], None], on_latched: Callable[[], None],
                 decode_setpoint: Callable[[bytes], object], log):
        self.settings, self.state, self.log = settings, state, log
        self.joint = settings.servo.joint
        self.lockstep = settings.clock_mode == 'lockstep'
        self.servo = JointServo(settings.servo, flags=state)
        self.servo.energised = False  # until the lifecycle activates it
        self.publish_effort, self.publish_state = publish_effort, publish_state
        self._wait_for_setpoints, self._on_latched = wait_for_setpoints, on_latched
        self._decode_setpoint = decode_setpoint
        # Both go out every tick: serialized here (cdr.py), not through rclpy's converters.
        self.effort_cdr = JointStateWriter([self.joint], 0, 0, 1)
        n = len(SERVO_STATE_FIELDS)
        self.state_cdr = Float64MultiArrayWriter(','.join(SERVO_STATE_FIELDS), n, n)
        self.joint_states_reader = JointEntryReader(self.joint)
        self.setpoint_layout = SetpointWriter(self.joint)  # the master's layout, to read
        self.compiled_tick = None  # the compiled tick, where it runs (fast_tick)
        self._reading_value: JointReading | None = None
        self._last_output_value = None
        self.rejected = 0
        self.last_rejection = ''
        self._last_reject_log = 0.0

    # --- the last tick's reading and output (the compiled tick keeps its own until asked) --

    @property
    def reading(self) -> JointReading | None:
        if self.state.tick_in_c:
            self._take_compiled_tick()
        return self._reading_value

    @reading.setter
    def reading(self, value: JointReading | None) -> None:
        if self.state.tick_in_c:
            self._take_compiled_tick()
        self._reading_value = value

    @property
    def last_output(self):
        if self.state.tick_in_c:
            self._take_compiled_tick()
        return self._last_output_value

    @last_output.setter
    def last_output(self, value) -> None:
        if self.state.tick_in_c:
            self._take_compiled_tick()
        self._last_output_value = value

    def _take_compiled_tick(self) -> None:
        """The reading and the output of the compiled tick that ran last, as the Python
        tick's objects (built only when asked: five objects per tick are a cost)."""
        self.state.tick_in_c = False
        self._reading_value = self.compiled_tick.reading()
        self._last_output_value = self.compiled_tick.output()

    # --- inputs ----------------------------------------------------------------------------

    def on_joint_states_raw(self, raw: bytes) -> None:
        """/joint_states read in place: this joint's entry, no deserialization (cdr.py)."""
        try:
            entry = self.joint_states_reader.read(raw)
        except InvalidInputError as err:
            self.reject(f'/joint_states rejected: {err}')
            return
        if entry.position is None or entry.velocity is None:
            self.reject(f'/joint_states without a usable entry for {self.joint}')
            return
        state, t = self.state, entry.stamp_ns
        # Stamps are sim time. Older than the last step: a late sample, dropped. Far ahead of
        # it: no sim steps like that, never latched. A slave that lost its sensor takes the
        # next reading whatever its stamp (the sim may have restarted; its brake stays on).
        if not state.sensor_lost:
            if t < state.last_stamp:
                return  # stale or duplicated older sample
            if state.last_stamp >= 0 and t - state.last_stamp > MAX_STAMP_JUMP_NS:
                self.reject(f'/joint_states stamped {(t - state.last_stamp) * 1e-9:.3g} s '
                            f'after the last step (over {MAX_STAMP_JUMP_S:g} s) ignored')
                return
        if state.last_stamp < 0 or state.sensor_lost:  # set-points are judged from here on
            state.setpoints.drop_after(t + MAX_SETPOINT_LEAD_NS)
        # A re-sent step is sensor data too: the sim is there, waiting for a slower peer
        # (under heavy loss a slave would otherwise latch 'sensor data lost').
        state.last_reading_wall = time.monotonic()
        if t == state.last_stamp and state.last_command is not None:
            self.publish_effort(state.last_command)  # the sim asked again: same answer
            return
        if state.sensor_lost:
            state.sensor_lost = False
            self.log.warning(f'{self.joint}: sensor data is back (brake stays latched until '
                             'the master re-enables)')
        effort = 0.0 if entry.effort is None else entry.effort
        self.reading = JointReading(t, entry.position, entry.velocity, effort)
        self.try_tick()

    def on_setpoint_raw(self, raw: bytes) -> None:
        """A set-point of the master's own layout read in place (cdr.py); any other message
        decoded in full. Both take the same checks (conversions.setpoint_from_fields)."""
        fields = self.setpoint_layout.fields(raw)
        try:
            if fields is not None:
                sp = setpoint_from_fields(*fields)
            else:
                sp = setpoint_from_msg(self._decode_setpoint(raw), self.joint)
        except InvalidInputError as err:
            self.reject(f'set-point rejected: {err}')
            return
        except RuntimeError as err:  # rclpy: bytes that are no JointTrajectory
            self.reject(f'set-point rejected: malformed message ({err})')
            return
        self.on_valid_setpoint(sp)

    def on_valid_setpoint(self, sp: Setpoint) -> None:
        state = self.state
        if state.last_stamp >= 0 and sp.stamp_ns - state.last_stamp > MAX_SETPOINT_LEAD_NS:
            self.reject(f'set-point stamped {(sp.stamp_ns - state.last_stamp) * 1e-9:.3g} s '
                        f'ahead of the last step (over {MAX_SETPOINT_LEAD_S:g} s) ignored')
            return
        if not state.setpoints.offer(sp, state.last_stamp):
            if state.setpoints.is_stale(sp, state.last_stamp):
                self.reject('stale set-point (older than the newest, its interval is over) '
                            'ignored')
            return
        state.master_lost = False
        self.try_tick()

    # --- the tick --------------------------------------------------------------------------

    def try_tick(self) -> None:
        state, reading = self.state, self.reading
        if reading is None or reading.stamp_ns == state.last_stamp:
            return
        sp = state.setpoints.at(reading.stamp_ns)
        due = sp is None or reading.stamp_ns >= sp.expires_ns
        if self.lockstep and due and not state.master_lost:
            if state.waiting_since is None and state.setpoints:  # not before the first one
                state.waiting_since = time.monotonic()
            self._wake_on_setpoints(True)
            return  # lockstep: the master's set-point for this step is on its way
        state.waiting_since = None
        if state.woken_by_setpoints:
            self._wake_on_setpoints(False)
        out = self.servo.update(reading, sp)
        if self.servo.latched:
            self._on_latched()
        state.last_stamp = reading.stamp_ns
        self.last_output = out
        state.last_command = self.effort_cdr.serialize(out.command.stamp_ns,
                                                       effort=(out.command.effort_nm,))
        self.publish_effort(state.last_command)
        if state.state_readers:
            self.publish_state(self.state_cdr.serialize(out.state.as_tuple()))
        state.ticks += 1
        state.saturated_ticks += out.state.saturated

    def _wake_on_setpoints(self, wake: bool) -> None:
        if wake != self.state.woken_by_setpoints:
            self.state.woken_by_setpoints = wake
            self._wait_for_setpoints(wake)

    # --- watchdogs -------------------------------------------------------------------------

    def master_lost(self, left: bool) -> None:
        """The master's liveliness lapsed (``left``: it ended): hold, then brake."""
        if not self.state.setpoints:
            return
        self.state.master_lost = True
        if left:  # a run's planned end: the same stop
            self.log.info(f'{self.joint}: master left: hold, then brake')
        else:  # its lease lapsed: hung, killed, cut off
            self.log.error(f'{self.joint}: master lost (liveliness): hold, then brake')
        self.try_tick()

    def sensor_silent(self, now: float) -> bool:
        """No /joint_states for the timeout (the hardware is gone): latch the brake. True
        the first time it finds so."""
        s, state = self.settings, self.state
        timeout = s.lockstep_wait_timeout_s if self.lockstep else s.sensor_timeout_s
        if state.sensor_lost or not state.ticks or now - state.last_reading_wall <= timeout:
            return False
        state.sensor_lost = True
        self.servo.brake('sensor data lost')
        self.log.error(f'{self.joint}: no /joint_states for {timeout:.2f} s: the actuator '
                       'side is gone; no commands, brake latched')
        return True

    def setpoint_overdue(self, now: float) -> None:
        """Lockstep: a set-point that never comes must not freeze the robot (hold, then
        brake)."""
        waiting, timeout = self.state.waiting_since, self.settings.lockstep_wait_timeout_s
        if waiting is None or now - waiting <= timeout:
            return
        self.log.error(f'{self.joint}: no set-point from the master for {timeout:.2f} s wall: '
                       'hold, then brake')
        self.state.master_lost = True
        self.try_tick()

    def reject(self, why: str) -> None:
        """Count a rejected input and say why (at most once a second)."""
        self.rejected += 1
        self.last_rejection = why
        now = time.monotonic()
        if now - self._last_reject_log > 1.0:
            self._last_reject_log = now
            self.log.warning(f'{self.joint}: {why} (rejected so far: {self.rejected})')
