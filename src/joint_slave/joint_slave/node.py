"""The joint slave node: a thin shell around :class:`~lower_body_control.servo.JointServo`.

Subscribes ``/joint_states`` (its joint's reading) and its set-point topic; publishes its
effort command, its servo state (while anyone subscribes) and ``/diagnostics``. In lockstep
it answers every sim step exactly once, after the set-point that step needs has arrived.
The nominal tick runs in C (``fast_tick.py``): under LeanExecutor in Fast DDS's receive
thread, where the set-points are filed too; every other case runs the Python code here.

It is a lifecycle node: the joint is energised only once configured and activated
(``autostart`` does both at start-up, like a lifecycle manager would); deactivation latches
the damped brake. Its heartbeat topic carries MANUAL_BY_TOPIC liveliness, asserted from the
control loop, so the sim and the master notice within one lease when it dies, freezes or
hangs; it watches the master's liveliness (on the set-points) the same way.

Run: ``ros2 run joint_slave slave --ros-args -p joint:=right_knee_pitch`` (or the ``slave``
console script of the pip install).
"""
from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from joint_slave.config import declare_and_load
from joint_slave.diagnostics import slave_status
from joint_slave.fast_tick import (
    ReceiveThreadTick,
    make_fast_tick,
    make_loop_state,
    receive_thread_available,
)
from joint_slave.loop_state import MAX_SETPOINT_LEAD_NS, MAX_STAMP_JUMP_NS
from lower_body_control.servo import JointServo
from lower_body_msgs_py import topics
from lower_body_msgs_py.cdr import (
    Float64MultiArrayWriter,
    JointEntryReader,
    JointStateWriter,
    SetpointWriter,
)
from lower_body_msgs_py.conversions import setpoint_from_fields, setpoint_from_msg, time_msg
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.rates import MAX_SETPOINT_LEAD_S, MAX_STAMP_JUMP_S
from lower_body_msgs_py.values import SERVO_STATE_FIELDS, JointReading
from lower_body_runtime import qos, scheduling
from lower_body_runtime.executor import RCLError, executor_kind, hot_path, raw_publish, set_lazy
from lower_body_runtime.node_process import run_node
from lower_body_runtime.supervision import writer_left
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory


class SlaveNode(LifecycleNode):
    """One joint's servo on the ROS graph."""

    def __init__(self, name: str = 'joint_slave', **kwargs):
        super().__init__(name, **kwargs)
        self.settings = declare_and_load(self)
        self.joint = self.settings.servo.joint
        self._active = False
        self.lockstep = self.settings.clock_mode == 'lockstep'
        # What the loop remembers, in one object its servo and the C tick use too.
        self.loop = make_loop_state(self.lockstep, time.monotonic())
        self.servo = JointServo(self.settings.servo, flags=self.loop)
        self.servo.energised = False  # until the lifecycle activates it
        self._reading_value: JointReading | None = None  # the C tick's: loop.tick_in_c
        self._last_output_value = None
        self.rejected = 0
        self.last_rejection = ''
        self._last_reject_log = 0.0

        supervised = qos.supervised(self.settings.lease_s)
        self.pub_effort = self.create_publisher(
            JointState, topics.effort_command(self.joint), qos.CONTROL)
        # The servo state is for the recorder and tools: published only while one listens.
        # Asking rmw for the reader count every tick is too costly; the count is kept from
        # the matched event instead, and refreshed by the 50 ms watchdog.
        self.pub_state = self.create_publisher(
            Float64MultiArray, topics.state(self.joint), qos.CONTROL,
            event_callbacks=PublisherEventCallbacks(matched=self._on_state_matched))
        # Liveliness on a topic of its own: the sim and the master watch it without taking
        # a sample per tick, and the 1 kHz writers above carry no liveliness bookkeeping.
        self.pub_heartbeat = self.create_publisher(Empty, topics.heartbeat(self.joint),
                                                   supervised)
        # Both go out every servo tick: serialized here (cdr.py), not through rclpy's converters.
        self._effort_cdr = JointStateWriter([self.joint], 0, 0, 1)
        self._publish_effort = raw_publish(self.pub_effort)
        n = len(SERVO_STATE_FIELDS)
        self._state_cdr = Float64MultiArrayWriter(','.join(SERVO_STATE_FIELDS), n, n)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        self._joint_states_reader = JointEntryReader(self.joint)
        self._setpoint_layout = SetpointWriter(self.joint)  # the master's layout, to read
        # The nominal tick in C, every other case in Python (fast_tick.py).
        self._tick_callback = make_fast_tick(self, self._on_joint_states_raw)
        joint_states = self.create_subscription(JointState, topics.JOINT_STATES,
                                                self._tick_callback, qos.LOOP_READER, raw=True)
        # Its services and QoS events polled every 50 ms in lockstep (LeanExecutor's cold
        # tier; 10 ms by default): nothing there is urgent while sim time waits for the
        # slaves (the master's liveliness is the set-point wait's to judge, the watchdogs
        # are timers), and with the tick in the receive thread these polls would be a
        # large share of the executor's wake-ups.
        self.cold_period_s = 0.05 if self.lockstep else None
        self._setpoint_sub = self.create_subscription(
            JointTrajectory, topics.setpoint(self.joint), self._on_setpoint_raw,
            qos.setpoint_reader(self.settings.lease_s, self.lockstep), raw=True,
            event_callbacks=SubscriptionEventCallbacks(liveliness=self._on_master_liveliness))
        # Set-points come periods ahead of their tick: filed when the next /joint_states
        # wakes the slave, not by a wake-up of their own, except while a lockstep tick
        # waits for one (runtime.set_lazy; loop.woken_by_setpoints).
        # Under LeanExecutor the C tick and the set-points' filing run in Fast DDS's receive
        # thread (fast_tick.py): the executor then takes neither reader.
        self.receive_thread_ticks = (
            (ReceiveThreadTick(self, self._tick_callback, joint_states, self._setpoint_sub),)
            if receive_thread_available(self._tick_callback) else ())
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self._on_watchdog, clock=wall)
        self.create_timer(self.settings.lease_s / 4, self._assert_alive, clock=wall)
        self.create_timer(0.5, self._publish_diagnostics, clock=wall)
        if self.settings.autostart:
            self.trigger_configure()
            self.trigger_activate()
        scheduling.apply_from_parameter(self, realtime=not self.lockstep)
        g = self.settings.servo.gains
        lean = executor_kind() == 'lean'  # the receive thread and the rcl wait are its
        tick = ('C, in the receive thread' if self.receive_thread_ticks and lean else
                'C' if self._tick_callback != self._on_joint_states_raw else 'Python')
        spun = f'executor wait: {hot_path()}' if lean else "rclpy's SingleThreadedExecutor"
        self.get_logger().info(
            f'{self.joint}: {self.settings.mode} servo, ω_n={g.natural_frequency_rad_s:.1f} '
            f'rad/s, ζ={g.damping_ratio:.2f}, {self.settings.clock_mode}, tick in {tick} '
            f'({spun})')

    # --- what tools and tests read -----------------------------------------------------

    @property
    def ticks(self) -> int:
        return self.loop.ticks

    @property
    def saturated_ticks(self) -> int:
        return self.loop.saturated_ticks

    @property
    def sensor_lost(self) -> bool:
        return self.loop.sensor_lost

    # --- the last tick's reading and output (the C tick keeps its own until asked) --------

    @property
    def _reading(self) -> JointReading | None:
        if self.loop.tick_in_c:
            self._take_c_tick()
        return self._reading_value

    @_reading.setter
    def _reading(self, value: JointReading | None) -> None:
        if self.loop.tick_in_c:
            self._take_c_tick()
        self._reading_value = value

    @property
    def _last_output(self):
        if self.loop.tick_in_c:
            self._take_c_tick()
        return self._last_output_value

    @_last_output.setter
    def _last_output(self, value) -> None:
        if self.loop.tick_in_c:
            self._take_c_tick()
        self._last_output_value = value

    def _take_c_tick(self) -> None:
        """The reading and the output of the C tick that ran last, as the Python tick's
        objects (built only when asked: five objects per tick are a cost in Python)."""
        self.loop.tick_in_c = False
        self._reading_value = self._tick_callback.reading()
        self._last_output_value = self._tick_callback.output()

    # --- lifecycle -------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Settings were validated at construction; nothing is energised yet."""
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Energise the joint and clear a latched brake."""
        self._active = True
        self.servo.enable()
        self.loop.master_lost = False
        self.get_logger().info(f'{self.joint}: active (energised)')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Latch the damped brake (the joint stays powered, IEC 60204-1 stop category 2)."""
        self._active = False
        self.servo.brake('deactivated')
        self.get_logger().warning(f'{self.joint}: deactivated: brake latched '
                                  f'({self.servo.latch_reason})')
        return super().on_deactivate(state)

    def _deactivate_self(self) -> None:
        """The servo latched its brake: mirror it in the lifecycle (re-enable = activate)."""
        if not self._active:
            return
        self._active = False
        try:
            self.trigger_deactivate()
        except RCLError as err:  # a transition requested by the master is under way
            self.get_logger().warning(f'{self.joint}: lifecycle deactivate skipped: {err}')

    def _assert_alive(self) -> None:
        """Liveliness from the control loop: this timer only runs while no callback hangs.

        Only from the first sensor reading on: a slave that does not hear the actuator side
        is not up. Discovery may match a slave's /joint_states reader to the sim's writer
        late, and the master must not start the task with that joint braked by the sim's
        watchdog: it waits for that slave."""
        if self._reading is None:
            return
        try:
            self.pub_heartbeat.assert_liveliness()
        except (RuntimeError, RCLError) as err:
            if self.context.ok():  # not a race with shutdown: say it, the watchers will act
                self.get_logger().error(f'{self.joint}: liveliness not asserted: {err}',
                                        throttle_duration_sec=1.0)

    def _on_master_liveliness(self, info) -> None:
        # In lockstep the set-point wait timeout decides (sim time stands still meanwhile):
        # acting on a lapsed lease there would make runs on a loaded machine differ.
        if self.lockstep:
            return
        if info.alive_count == 0 and self.loop.setpoints:
            self.loop.master_lost = True
            if writer_left(info):  # the master ended (a run's planned end): the same stop
                self.get_logger().info(f'{self.joint}: master left: hold, then brake')
            else:  # its lease lapsed: hung, killed, cut off
                self.get_logger().error(f'{self.joint}: master lost (liveliness): hold, then '
                                        'brake')
            self._try_tick()
        elif info.alive_count > 0 and info.alive_count_change > 0:
            self.get_logger().info(f'{self.joint}: master alive')

    # --- inputs ----------------------------------------------------------------------------

    def _on_joint_states_raw(self, raw: bytes) -> None:
        """/joint_states read in place: this joint's entry, no deserialization (cdr.py)."""
        try:
            entry = self._joint_states_reader.read(raw)
        except InvalidInputError as err:
            self._reject(f'/joint_states rejected: {err}')
            return
        if entry.position is None or entry.velocity is None:
            self._reject(f'/joint_states without a usable entry for {self.joint}')
            return
        loop, t = self.loop, entry.stamp_ns
        # Stamps are sim time. Older than the last step: a late sample, dropped. Far ahead of
        # it: no sim steps like that, never latched. A slave that lost its sensor takes the
        # next reading whatever its stamp (the sim may have restarted; its brake stays on).
        if not loop.sensor_lost:
            if t < loop.last_stamp:
                return  # stale or duplicated older sample
            if loop.last_stamp >= 0 and t - loop.last_stamp > MAX_STAMP_JUMP_NS:
                self._reject(f'/joint_states stamped {(t - loop.last_stamp) * 1e-9:.3g} s '
                             f'after the last step (over {MAX_STAMP_JUMP_S:g} s) ignored')
                return
        if loop.last_stamp < 0 or loop.sensor_lost:  # set-points are judged from here on
            loop.setpoints.drop_after(t + MAX_SETPOINT_LEAD_NS)
        # A re-sent step is sensor data too: the sim is there, waiting for a slower peer
        # (under heavy loss a slave would otherwise latch 'sensor data lost').
        loop.last_reading_wall = time.monotonic()
        if t == loop.last_stamp and loop.last_command is not None:
            self._publish_effort(loop.last_command)  # the sim asked again: same answer
            return
        if loop.sensor_lost:
            loop.sensor_lost = False
            self.get_logger().warning(f'{self.joint}: sensor data is back (brake stays latched '
                                      'until the master re-enables)')
        effort = 0.0 if entry.effort is None else entry.effort
        self._reading = JointReading(t, entry.position, entry.velocity, effort)
        self._try_tick()

    def _on_setpoint_raw(self, raw: bytes) -> None:
        """A set-point of the master's own layout read in place (cdr.py); any other message
        decoded in full. Both take the same checks (conversions.setpoint_from_fields)."""
        fields = self._setpoint_layout.fields(raw)
        try:
            if fields is not None:
                sp = setpoint_from_fields(*fields)
            else:
                sp = setpoint_from_msg(deserialize_message(raw, JointTrajectory), self.joint)
        except InvalidInputError as err:
            self._reject(f'set-point rejected: {err}')
            return
        except RuntimeError as err:  # rclpy: bytes that are no JointTrajectory
            self._reject(f'set-point rejected: malformed message ({err})')
            return
        self._on_valid_setpoint(sp)

    def _on_valid_setpoint(self, sp) -> None:
        loop = self.loop
        if loop.last_stamp >= 0 and sp.stamp_ns - loop.last_stamp > MAX_SETPOINT_LEAD_NS:
            self._reject(f'set-point stamped {(sp.stamp_ns - loop.last_stamp) * 1e-9:.3g} s '
                         f'ahead of the last step (over {MAX_SETPOINT_LEAD_S:g} s) ignored')
            return
        if not loop.setpoints.offer(sp, loop.last_stamp):
            if loop.setpoints.is_stale(sp, loop.last_stamp):
                self._reject('stale set-point (older than the newest, its interval is over) '
                             'ignored')
            return
        self.loop.master_lost = False
        self._try_tick()

    # --- the tick --------------------------------------------------------------------------

    def _try_tick(self) -> None:
        loop, reading = self.loop, self._reading
        if reading is None or reading.stamp_ns == loop.last_stamp:
            return
        sp = loop.setpoints.at(reading.stamp_ns)
        due = sp is None or reading.stamp_ns >= sp.expires_ns
        if self.lockstep and due and not loop.master_lost:
            if loop.waiting_since is None and loop.setpoints:  # not before the first one
                loop.waiting_since = time.monotonic()
            self._wake_on_setpoints(True)
            return  # lockstep: the master's set-point for this step is on its way
        loop.waiting_since = None
        if loop.woken_by_setpoints:
            self._wake_on_setpoints(False)
        out = self.servo.update(reading, sp)
        if self.servo.latched and self._active:
            self._deactivate_self()
        loop.last_stamp = reading.stamp_ns
        self._last_output = out
        loop.last_command = self._effort_cdr.serialize(out.command.stamp_ns,
                                                       effort=(out.command.effort_nm,))
        self._publish_effort(loop.last_command)
        if loop.state_readers:
            self.pub_state.publish(self._state_cdr.serialize(out.state.as_tuple()))
        loop.ticks += 1
        loop.saturated_ticks += out.state.saturated

    def _on_state_matched(self, info) -> None:
        self.loop.state_readers = info.current_count

    def _wake_on_setpoints(self, wake: bool) -> None:
        if wake != self.loop.woken_by_setpoints:
            self.loop.woken_by_setpoints = wake
            set_lazy(self, self._setpoint_sub, not wake)

    def destroy_node(self):
        for tick in self.receive_thread_ticks:  # before rmw frees the reader it runs in
            tick.detach(deliver=False)
        return super().destroy_node()

    def _on_watchdog(self) -> None:
        """No sensor data (the hardware is gone) -> report and latch the brake; lockstep: a
        set-point that never comes must not freeze the robot."""
        self.loop.state_readers = self.pub_state.get_subscription_count()
        loop, now = self.loop, time.monotonic()
        timeout = (self.settings.lockstep_wait_timeout_s if self.lockstep
                   else self.settings.sensor_timeout_s)
        if not loop.sensor_lost and loop.ticks and now - loop.last_reading_wall > timeout:
            loop.sensor_lost = True
            self.servo.brake('sensor data lost')
            self._deactivate_self()
            self.get_logger().error(f'{self.joint}: no /joint_states for {timeout:.2f} s: the '
                                    'actuator side is gone; no commands, brake latched')
            self._publish_diagnostics()
        if self.loop.waiting_since is None:
            return
        if time.monotonic() - self.loop.waiting_since > self.settings.lockstep_wait_timeout_s:
            self.get_logger().error(
                f'{self.joint}: no set-point from the master for '
                f'{self.settings.lockstep_wait_timeout_s:.2f} s wall: hold, then brake')
            self.loop.master_lost = True
            self._try_tick()

    # --- reporting -------------------------------------------------------------------------

    def _reject(self, why: str) -> None:
        self.rejected += 1
        self.last_rejection = why
        now = time.monotonic()
        if now - self._last_reject_log > 1.0:
            self._last_reject_log = now
            self.get_logger().warning(f'{self.joint}: {why} (rejected so far: {self.rejected})')

    def _publish_diagnostics(self) -> None:
        status = slave_status(
            self.joint, self._last_output, latched=self.servo.latched,
            latched_reason=self.servo.latch_reason, ticks=self.ticks, rejected=self.rejected,
            saturated_ticks=self.saturated_ticks, master_lost=self.loop.master_lost,
            sensor_lost=self.sensor_lost,
            receive_thread_ticks=sum(t.tick.rx_counts[0] for t in self.receive_thread_ticks),
            last_rejection=self.last_rejection)
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = (time_msg(max(self.loop.last_stamp, 0)) if self.lockstep
                            else self.get_clock().now().to_msg())  # the sensor's time
        self.pub_diag.publish(arr)

def main(args: list[str] | None = None) -> int:
    """Console entry point (``ros2 run joint_slave slave``)."""
    return run_node('slave', SlaveNode, args)


if __name__ == '__main__':
    sys.exit(main())
