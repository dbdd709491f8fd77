"""The master node: plans the task and sends every driven joint its set-points.

A thin shell around :class:`~lower_body_control.planner.Planner`: on ``/joint_states`` at each
task tick it publishes one set-point per joint; it serves start/stop/hold/enable
(std_srvs/Trigger), accepts ``trajectory_msgs/JointTrajectory`` on
``/lower_body/joint_trajectory`` and supervises every slave.

Supervision: each slave's heartbeat topic carries MANUAL_BY_TOPIC liveliness asserted from the
slave's control loop. When one lapses the master stops the motion — every joint holds its
current desired position — reports it on ``/diagnostics`` and in the log, and after
``brake_after_s`` of sim time deactivates every slave (lifecycle), which latches their
damped brakes. A slave that comes back is reported; ``enable`` re-activates all slaves and
holds the measured posture.

This module is the wiring: the task tick is :mod:`.task_tick`, the supervision
:mod:`.supervisor` (the graph it reads :mod:`.slave_graph`), the commands :mod:`.commands`,
the run's end :mod:`.run_end`, the status :mod:`.diagnostics`, the joint-state stamps it
believes :mod:`.stamps`, the inputs it refused :mod:`.rejections`.
"""
from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from lower_body_control.planner import Planner
from lower_body_control.tasks import make_task
from lower_body_master import config, rejections
from lower_body_master.commands import Commands, trigger_handler
from lower_body_master.config import declare_and_load
from lower_body_master.diagnostics import master_diagnostics, master_status
from lower_body_master.ground_loop import GroundLoop
from lower_body_master.rejections import Rejections
from lower_body_master.run_end import RunEnd
from lower_body_master.slave_graph import RosSlaveGraph
from lower_body_master.stamps import StampGate, Verdict
from lower_body_master.supervisor import SlaveSupervisor
from lower_body_master.task_tick import TaskTicker, measured_state
from lower_body_msgs_py import topics
from lower_body_msgs_py.cdr import JointStateView, SetpointWriter
from lower_body_msgs_py.conversions import header_stamp_ns_from_cdr, stamp_ns, time_msg
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_runtime import qos, scheduling
from lower_body_runtime.executor import RCLError
from lower_body_runtime.node_process import run_node
from lower_body_runtime.senders import SenderGuard, expected_writer
from lower_body_runtime.supervision import KeepAlive
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory


class MasterNode(Node):
    """Task planning and synchronisation of the joint slaves."""

    def __init__(self, name: str = 'master', **kwargs):
        super().__init__(name, **kwargs)
        self.settings = s = declare_and_load(self)
        self.planner = Planner(s.joints, s.mode, s.task_period_ns, s.servo_model, s.dynamics,
                               s.compensation, s.robot)
        lockstep = s.clock_mode == 'lockstep'
        self.rejections = Rejections(config.REJECTION_LOG_PERIOD_S)
        tolerance_s = config.LOCKSTEP_STAMP_TOLERANCE_S if lockstep \
            else config.REALTIME_STAMP_TOLERANCE_S
        self.stamps = StampGate(lockstep, round(tolerance_s * 1e9), config.STREAM_CONFIRM_STATES)
        setpoints = qos.setpoint_writer(s.lease_s, lockstep)
        self.pubs = [self.create_publisher(JointTrajectory, topics.setpoint(j), setpoints)
                     for j in s.joints]
        self.alive = KeepAlive(self.pubs)
        serializers = [SetpointWriter(j).serialize for j in s.joints]  # CDR made here
        self.ticker = TaskTicker(self.planner, s.task_period_ns, s.setpoint_lookahead,
                                 serializers, self.alive.publish,
                                 max_catch_up_periods=config.MAX_CATCH_UP_PERIODS)
        names = {j: s.slave_name_format.format(joint=j) for j in s.joints}
        self.slaves = RosSlaveGraph(self, names)  # their lifecycle clients; heartbeats below
        # Real time: the sim's clock runs whatever the graph does, so the task waits until
        # every slave is up (subscribed to its set-points, liveliness seen). Lockstep needs no
        # wait (the barrier holds the sim), and waiting would make the start time depend on
        # discovery, i.e. the runs differ.
        self.supervisor = SlaveSupervisor(
            names, s.lease_s, s.lockstep_grace_s if lockstep else 0.0, s.brake_after_s,
            awaiting=s.autostart and s.clock_mode == 'realtime', now_s=time.monotonic(),
            graph=self.slaves, log=self.get_logger(), act=self._apply)
        # the supervisor's own objects, under the names tests and tools read
        self.watch, self.stall = self.supervisor.watch, self.supervisor.stall
        self.lost, self.events = self.watch.lost, self.supervisor.events
        self.run_end = RunEnd(s.exit_when_done, s.settle_s, s.brake_after_s, self.get_logger(),
                              self.context.try_shutdown)
        self.commands = c = Commands(s, self.planner, self.ticker, self.supervisor,
                                     self._start_task)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        self._state_layout: dict = {}  # the names' layout JointStateView reuses
        states = self.create_subscription(JointState, s.joint_states_topic,
                                          self._on_joint_states_raw,
                                          qos.master_state_reader(lockstep), raw=True)
        # the states only from the sim's writer (senders.py)
        self.senders = SenderGuard(self, 'master')
        sim = expected_writer(self, 'sim_node_name', 'lower_body_sim', 'The joint states')
        if sim:
            self.senders.restrict(states, [sim])
        self.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY, self._on_trajectory,
                                 qos.TRAJECTORY)
        self.slaves.watch_heartbeats(s.lease_s, self._on_slave_liveliness)
        self.ground = None  # a ground walk's loops on the IMU and the foot wrenches
        if s.task == 'ground_walk':
            self.ground = GroundLoop(s, lambda why: self._reject(rejections.STATES, why),
                                     self.get_logger().warning)
            self._ground_subs = [self.create_subscription(Imu, topics.IMU, self.ground.on_imu,
                                                          qos.CONTROL)]
            for side, topic in topics.FOOT_WRENCH.items():
                self._ground_subs.append(self.create_subscription(
                    WrenchStamped, topic,
                    lambda msg, side=side: self.ground.on_wrench(side, msg), qos.CONTROL))
        for topic, decide in ((topics.MASTER_START, c.start), (topics.MASTER_STOP, c.stop),
                              (topics.MASTER_HOLD, c.hold), (topics.MASTER_TURN, c.turn),
                              (topics.MASTER_ENABLE, lambda: c.enable(time.monotonic()))):
            self.create_service(Trigger, topic, trigger_handler(decide))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.5, self._publish_diagnostics, clock=wall)
        if not lockstep:  # lockstep set-points carry no liveliness (qos.setpoint_writer)
            self.create_timer(s.lease_s / 3, self._assert_alive, clock=wall)
        self.create_timer(0.05, self._poll_watch, clock=wall)
        scheduling.apply_from_parameter(self, realtime=s.clock_mode == 'realtime')
        self.get_logger().info(f'master: {len(s.joints)} joints, {s.mode}, task {s.task!r}, '
                               f'{1e9 / s.task_period_ns:.0f} Hz, {s.clock_mode}'
                               + ('' if s.compensation is None else
                                  f', link compensation {s.link_compensation}'))

    # The state the modules hold, read by tests and tools.
    ticks = property(lambda self: self.ticker.ticks)
    rejected = property(lambda self: self.rejections.total)
    exit_code = property(lambda self: self.run_end.exit_code)
    _last_tick_ns = property(lambda self: self.ticker.last_tick_ns)
    _lost_at_ns = property(lambda self: self.supervisor.lost_at_ns)
    _braked = property(lambda self: self.supervisor.braked)

    # --- the task tick ---------------------------------------------------------------------

    def _on_joint_states_raw(self, raw: bytes) -> None:
        """Between task ticks only the stamp matters: read it from the CDR bytes, and
        deserialize only a tick's message (or the sim's re-send of the last tick)."""
        try:
            t = header_stamp_ns_from_cdr(raw)
        except InvalidInputError:
            t = None
        if self.ticker.skips(t):
            return
        try:  # read in place (cdr.JointStateView), not converted field by field by rclpy
            msg = JointStateView(raw, self._state_layout)
        except InvalidInputError as err:
            self._reject(rejections.STATES, f'/joint_states: {err}')
            return
        self._on_joint_states(msg)

    def _on_joint_states(self, msg: JointState | JointStateView) -> None:
        t = stamp_ns(msg.header.stamp)
        if t == self.ticker.last_tick_ns:
            self.ticker.resend()  # the sim re-sent this step: one set-point may be lost
            return
        if self.ticker.skips(t) or not self._believe(t):
            return
        try:
            q, v = measured_state(msg, self.settings.robot.all_joints)
        except InvalidInputError as err:
            self._reject(rejections.STATES, str(err))
            return
        if self.ticker.take(t, q, v) and self.settings.autostart \
                and not self.supervisor.awaiting:
            self._start_task(t)
        if self.supervisor.brake_due(t):
            self.supervisor.set_active(False)
        if self.ground is not None:
            self._feed_ground(t)
        self.ticker.tick(t)
        self.run_end.check(t, self.planner, self.supervisor)

    def _believe(self, t: int) -> bool:
        """Whether the state stamped ``t`` is plausible (:mod:`.stamps`); a state from
        beyond the newest plausible time is refused, counted and logged."""
        verdict = self.stamps.check(t, horizon_ns=self.ticker.next_plan_ns,
                                    steady_ns=time.monotonic_ns(),
                                    clock_ns=self.get_clock().now().nanoseconds)
        if verdict is Verdict.FUTURE:
            self._reject(rejections.FUTURE_STAMPS,
                         f'/joint_states stamped {t * 1e-9:.3f} s, beyond the newest '
                         f'plausible time {self.stamps.bound_ns * 1e-9:.3f} s: ignored')
            return False
        if verdict is Verdict.CONFIRMED:
            self.get_logger().warning(
                f'master: {config.STREAM_CONFIRM_STATES} consecutive joint states beyond the '
                f'newest plausible time, none in between: the stream moved on, following it '
                f'from {t * 1e-9:.3f} s')
        return True

    def _start_task(self, t: int) -> None:
        if self.supervisor.conflicts:  # not the stack supervised: no task
            self.get_logger().error(f'master: task {self.settings.task!r} not started: two '
                                    f'nodes named {sorted(self.supervisor.conflicts)}')
            return
        task = make_task(self.settings.task, self.settings, self.ticker.q)
        if self.ground is not None:
            self.ground.start(task)
        if task is not None:
            self.planner.run(task, t, self.settings.task)
            self.run_end.restart()
            self._publish_diagnostics()  # the task's start (sim time) on record at once
            self.get_logger().info(f'master: task {self.settings.task!r} started at '
                                   f'{t * 1e-9:.3f} s')

    def _feed_ground(self, t: int) -> None:
        """The ground loops' tick. First take what the sensors' readers hold and the
        executor has not handed out yet: the tick's readings are a period old, but the
        executor may be behind."""
        for sub in self._ground_subs:
            while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                sub.callback(taken[0])
        self.ground.tick(t, self.planner, self.ticker.q, self.ticker.next_change_ns)

    # --- inputs ----------------------------------------------------------------------------

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            self.commands.trajectory(msg)
        except InvalidInputError as err:
            self._reject(rejections.TRAJECTORIES, str(err))
            return
        self.run_end.restart()
        self.get_logger().info(f'master: trajectory of {len(msg.points)} points accepted')

    def _on_set_parameters(self, parameters):
        """Run-time change of ``gait_period_s``: the CPG blends to it at the next tick."""
        for p in parameters:
            if p.name != 'gait_period_s':
                continue
            try:
                self.commands.gait_period(p.value)
            except InvalidInputError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    # --- supervision -----------------------------------------------------------------------

    def _assert_alive(self) -> None:
        try:
            self.alive.beat()  # only the set-point topics idle since the last beat
        except (RuntimeError, RCLError):  # racing with shutdown: nothing to assert
            pass

    def _on_slave_liveliness(self, joint: str, info) -> None:
        self.supervisor.on_liveliness(joint, info.alive_count > 0, time.monotonic())

    def _poll_watch(self) -> None:
        now = time.monotonic()
        self.supervisor.poll(now)
        if self.supervisor.awaiting and self.ticker.q is not None \
                and self.supervisor.all_up(now):
            self._start_task(self.ticker.next_change_ns)

    def on_name_conflicts(self, names: frozenset[str]) -> None:
        """The node names two nodes claim together, from the process's duplicate guard
        (:mod:`lower_body_runtime.duplicates`): a new one stops the motion."""
        if self.supervisor.name_conflicts(names, self.ticker.last_tick_ns, time.time()):
            self.commands.hold()
        self._publish_diagnostics()

    def _slaves_not_up(self) -> dict[str, str]:
        """Slaves not yet subscribed to their set-points or not yet seen alive, and why."""
        return self.supervisor.not_up()

    def _apply(self, joint: str, what: str | None) -> None:
        """Act on a slave declared lost or back by the liveliness watch."""
        if self.supervisor.react(joint, what, time.time(), self.ticker.last_tick_ns):
            self.commands.hold()  # stop the motion: every joint holds its desired position
        if what:
            self._publish_diagnostics()

    # --- reporting -------------------------------------------------------------------------

    def _reject(self, kind: str, why: str) -> None:
        line = self.rejections.record(kind, why, time.monotonic())
        if line:
            self.get_logger().warning(line)

    def _publish_diagnostics(self) -> None:
        sup = self.supervisor
        status = master_status(self.planner, ticks=self.ticker.ticks,
                               rejections=self.rejections,
                               grid_restarts=self.ticker.grid_restarts,
                               silent=sup.watch.silent, lost=sup.lost, braked=sup.braked,
                               conflicts=sup.conflicts, senders=self.senders.values(),
                               foreign_writers=self.senders.error)
        stamp = (time_msg(max(self.ticker.last_tick_ns, 0))  # the states' time
                 if self.settings.clock_mode == 'lockstep' else self.get_clock().now().to_msg())
        self.pub_diag.publish(master_diagnostics(stamp, status))


def main(args: list[str] | None = None) -> int:
    """Console entry point (``ros2 run lower_body_master master``)."""
    return run_node('master', MasterNode, args)


if __name__ == '__main__':
    sys.exit(main())
