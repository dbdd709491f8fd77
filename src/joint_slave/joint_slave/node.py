"""The joint slave node: the ROS wiring of its loop (:class:`~joint_slave.loop.SlaveLoop`).

Subscribes ``/joint_states`` (its joint's reading) and its set-point topic; publishes its
effort command, its servo state (while anyone subscribes) and ``/diagnostics``. The nominal
tick runs compiled (``fast_tick.py``): under LeanExecutor in Fast DDS's receive thread,
where the set-points are filed too; every other case runs the loop's Python code.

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
from joint_slave.loop import SlaveLoop
from lower_body_msgs_py import topics
from lower_body_msgs_py.conversions import time_msg
from lower_body_runtime import qos, scheduling
from lower_body_runtime.executor import RCLError, executor_kind, hot_path, raw_publish, set_lazy
from lower_body_runtime.node_process import run_node
from lower_body_runtime.senders import SenderGuard, expected_writer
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
        self.settings = s = declare_and_load(self)
        self.joint = s.servo.joint
        self.lockstep = s.clock_mode == 'lockstep'
        self._active = False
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
                                                   qos.supervised(s.lease_s))
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        self.loop = SlaveLoop(
            s, make_loop_state(self.lockstep, time.monotonic()),
            publish_effort=raw_publish(self.pub_effort), publish_state=self.pub_state.publish,
            wait_for_setpoints=self._wait_for_setpoints, on_latched=self._deactivate_self,
            decode_setpoint=lambda raw: deserialize_message(raw, JointTrajectory),
            log=self.get_logger())
        self.servo = self.loop.servo
        # The nominal tick compiled, every other case in Python (fast_tick.py).
        self._tick_callback = make_fast_tick(self.loop, self.pub_effort, self.pub_state)
        joint_states = self.create_subscription(JointState, topics.JOINT_STATES,
                                                self._tick_callback, qos.LOOP_READER, raw=True)
        # Its services and QoS events polled every 50 ms in lockstep (LeanExecutor's cold
        # tier; 10 ms by default): nothing there is urgent while sim time waits for the
        # slaves (the master's liveliness is the set-point wait's to judge, the watchdogs
        # are timers), and with the tick in the receive thread these polls would be a
        # large share of the executor's wake-ups.
        self.cold_period_s = 0.05 if self.lockstep else None
        # Set-points come periods ahead of their tick: filed when the next /joint_states
        # wakes the slave, not by a wake-up of their own, except while a lockstep tick
        # waits for one (runtime.set_lazy, _wait_for_setpoints).
        self._setpoint_sub = self.create_subscription(
            JointTrajectory, topics.setpoint(self.joint), self.loop.on_setpoint_raw,
            qos.setpoint_reader(s.lease_s, self.lockstep), raw=True,
            event_callbacks=SubscriptionEventCallbacks(liveliness=self._on_master_liveliness))
        # /joint_states only from the sim's writer, set-points only from the master's
        # (senders.py; checked in every take, in C on the compiled paths).
        self.senders = SenderGuard(self, self.joint)
        for sub, writer in (
                (joint_states, expected_writer(self, 'sim_node_name', 'lower_body_sim',
                                               '/joint_states')),
                (self._setpoint_sub, expected_writer(self, 'master_node_name', 'master',
                                                     "This joint's set-points"))):
            if writer:
                self.senders.restrict(sub, [writer])
        # Under LeanExecutor the compiled tick and the set-points' filing run in Fast DDS's
        # receive thread (fast_tick.py): the executor then takes neither reader.
        self.receive_thread_ticks = (
            (ReceiveThreadTick(self, self._tick_callback, joint_states, self._setpoint_sub,
                               self.loop.on_setpoint_raw),)
            if receive_thread_available(self._tick_callback) else ())
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.05, self._on_watchdog, clock=wall)
        self.create_timer(s.lease_s / 4, self._assert_alive, clock=wall)
        self.create_timer(0.5, self._publish_diagnostics, clock=wall)
        if s.autostart:
            self.trigger_configure()
            self.trigger_activate()
        scheduling.apply_from_parameter(self, realtime=not self.lockstep)
        self._log_start()

    def _log_start(self) -> None:
        g = self.settings.servo.gains
        lean = executor_kind() == 'lean'  # the receive thread and the rcl wait are its
        tick = ('C, in the receive thread' if self.receive_thread_ticks and lean else
                'C' if self._tick_callback != self.loop.on_joint_states_raw else 'Python')
        spun = f'executor wait: {hot_path()}' if lean else "rclpy's SingleThreadedExecutor"
        self.get_logger().info(
            f'{self.joint}: {self.settings.mode} servo, ω_n={g.natural_frequency_rad_s:.1f} '
            f'rad/s, ζ={g.damping_ratio:.2f}, {self.settings.clock_mode}, tick in {tick} '
            f'({spun})')

    # --- what tools and tests read -----------------------------------------------------

    @property
    def ticks(self) -> int:
        return self.loop.state.ticks

    @property
    def sensor_lost(self) -> bool:
        return self.loop.state.sensor_lost

    # --- lifecycle -------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Settings were validated at construction; nothing is energised yet."""
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Energise the joint and clear a latched brake."""
        self._active = True
        self.servo.enable()
        self.loop.state.master_lost = False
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

    # --- liveliness ------------------------------------------------------------------------

    def _assert_alive(self) -> None:
        """Liveliness from the control loop: this timer only runs while no callback hangs.

        Only from the first sensor reading on: a slave that does not hear the actuator side
        is not up. Discovery may match a slave's /joint_states reader to the sim's writer
        late, and the master must not start the task with that joint braked by the sim's
        watchdog: it waits for that slave."""
        if self.loop.reading is None:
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
        if info.alive_count == 0:
            self.loop.master_lost(left=writer_left(info))
        elif info.alive_count > 0 and info.alive_count_change > 0:
            self.get_logger().info(f'{self.joint}: master alive')

    # --- the loop's wiring -----------------------------------------------------------------

    def _on_state_matched(self, info) -> None:
        self.loop.state.state_readers = info.current_count

    def _wait_for_setpoints(self, wake: bool) -> None:
        set_lazy(self, self._setpoint_sub, not wake)

    def _on_watchdog(self) -> None:
        """The sensor and the lockstep set-point watchdogs (SlaveLoop), every 50 ms."""
        self.loop.state.state_readers = self.pub_state.get_subscription_count()
        if self.loop.sensor_silent(time.monotonic()):
            self._deactivate_self()
            self._publish_diagnostics()
        self.loop.setpoint_overdue(time.monotonic())

    def destroy_node(self):
        for tick in self.receive_thread_ticks:  # before rmw frees the reader it runs in
            tick.detach(deliver=False)
        self.senders.close()
        return super().destroy_node()

    # --- reporting -------------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        loop, state = self.loop, self.loop.state
        status = slave_status(
            self.joint, loop.last_output, latched=self.servo.latched,
            latched_reason=self.servo.latch_reason, ticks=state.ticks, rejected=loop.rejected,
            saturated_ticks=state.saturated_ticks, master_lost=state.master_lost,
            sensor_lost=state.sensor_lost,
            receive_thread_ticks=sum(t.tick.rx_counts[0] for t in self.receive_thread_ticks),
            last_rejection=loop.last_rejection, senders=self.senders.values(),
            foreign_writers=self.senders.error)
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = (time_msg(max(state.last_stamp, 0)) if self.lockstep
                            else self.get_clock().now().to_msg())  # the sensor's time
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    """Console entry point (``ros2 run joint_slave slave``)."""
    return run_node('slave', SlaveNode, args)


if __name__ == '__main__':
    sys.exit(main())
