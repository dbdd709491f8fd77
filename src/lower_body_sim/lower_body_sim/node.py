"""The sim node: pybullet standing in for the hardware (the only node that knows it is a sim).

Lockstep: publish ``/joint_states`` and ``/clock`` for step k, wait for every driven joint's
effort command stamped k, apply them for one physics step, repeat. Real-time: a wall-clock
timer steps physics with the newest commands and counts late ones as deadline misses.
Joints nobody drives are held still by pybullet's own position motors.

Watchdog (the hardware's own): a joint whose slave is lost (its effort-command liveliness
lapses: killed, frozen or hung) or, in real time, whose newest command is older than
``command_timeout_s`` gets a damped brake −b·q̇ — never its last torque forever. In
lockstep the barrier stops waiting for a lost slave and takes it back when it returns.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lower_body_description.actuators import load_actuators
from lower_body_description.paths import urdf_path
from lower_body_msgs_py import topics
from lower_body_msgs_py.cdr import JointEntryReader, JointStateWriter
from lower_body_msgs_py.conversions import effort_command_from_entry, time_msg
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import EffortCommand
from lower_body_runtime import qos, scheduling
from lower_body_runtime.executor import executor_kind, liveliness_alive_count, raw_publish
from lower_body_runtime.node_process import run_node
from lower_body_runtime.receive_thread import ReceiveThreadCallbacks
from lower_body_runtime.receive_thread import available as receive_thread_available
from lower_body_runtime.supervision import AliveCount, LivelinessWatch
from lower_body_sim.command_layout import follow, make_command_layout
from lower_body_sim.config import declare_and_load
from lower_body_sim.effort_gate import in_c, make_effort_gate
from lower_body_sim.lockstep import ResendBackoff, make_step_barrier
from lower_body_sim.nominal_step import make_nominal_step
from lower_body_sim.physics import make_physics
from lower_body_sim.probe import StepProbe
from lower_body_sim.sensor import Sensor, SensorModel
from lower_body_sim.step_counter import make_step_counter
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty


class SimNode(Node):
    """pybullet behind ROS topics.

    ``own_process``: the node is its process's only one (:func:`main`), so its effort
    commands may be called back in Fast DDS's receive thread. With other nodes in
    the process (``bringup.inprocess``) Fast DDS delivers their publishes in the publishing
    thread, and a step taken there (its /joint_states publish ticking a slave that answers
    at once) would re-enter the listener of the reader it runs in.
    """

    def __init__(self, name: str = 'lower_body_sim', own_process: bool = False, **kwargs):
        super().__init__(name, **kwargs)
        self.settings = c = declare_and_load(self)
        self.clock_mode = c.clock_mode
        scheduling.apply_from_parameter(self, realtime=self.clock_mode == 'realtime')
        driven, dt, initial, rotor = c.driven, c.dt_s, c.initial_positions_rad, c.rotor_model
        self.clock_period_steps = c.clock_period_steps
        self.task_state_period = c.task_state_period_steps
        self.resend_s = c.resend_period_s
        self.resend = ResendBackoff(self.resend_s, c.resend_max_s, time.monotonic())
        self.max_steps = c.max_steps
        self.command_timeout_s = c.command_timeout_s
        self.brake_damping = c.brake_damping_nm_s_rad
        self.brake_stiffness = c.brake_stiffness_nm_rad
        self.wait_for = c.wait_for_subscribers
        self.wait_for_nodes = list(c.wait_for_nodes)
        self._started = self.wait_for == 0 and not self.wait_for_nodes
        self.probe_output = c.probe_output
        self._matched_at: float | None = None
        self._stepping_since: float | None = None  # wall time of the first real-time step
        self.never_commanded: list[str] = []  # reported once, see never_commanded_after_s
        self._never_commanded_reported = False
        self.stalled_on: list[str] = []  # lockstep: the joints of a reported stall, if any
        self.stall_message = ''  # and what it said

        actuators = load_actuators()
        self.dt_ns = round(dt * 1e9)
        self.links = c.links
        self.base = c.base
        ground = {} if c.base == 'fixed' else {'base': c.base, 'friction': c.ground_friction}
        self.physics = make_physics(str(urdf_path()), actuators, links=c.links,
                                    structural_damping_ratio=c.structural_damping_ratio,
                                    substeps=c.flexible_substeps, dt_s=dt, gui=c.gui,
                                    rotor_model=rotor,
                                    initial_positions=dict(zip(ALL_JOINTS, initial)), **ground)
        held = [j for j in ALL_JOINTS if j not in driven]
        if held:
            self.physics.hold_passive(held, {j: initial[ALL_JOINTS.index(j)] for j in held})
        if self.base != 'fixed':  # onto the soles, every joint held, before step 0
            self.physics.settle(c.ground_settle_s)
        self.sensor = Sensor(SensorModel.from_encoders(
            np.array([actuators[j].encoder_counts_per_rev for j in ALL_JOINTS]),
            np.array([actuators[j].gear_ratio for j in ALL_JOINTS]),
            quantise=c.quantise_encoders, position_noise_rad=c.position_noise_rad,
            velocity_noise_rad_s=c.velocity_noise_rad_s, seed=c.noise_seed))
        self.driven = tuple(driven)
        # The loop's state, which the C gate and the C step work on too (loop_state.py):
        # typed objects (the barrier, the step counter, the probe's ring, the physics'
        # cache, the commands' layouts) and arrays that they hold as buffers for their
        # life. So this node never rebinds applied, braked, _brake_at, _true_q, _true_v,
        # _latest or _latest_stamp: it writes them in place (test_sim_state.py checks it).
        self.barrier = make_step_barrier(self.driven, ALL_JOINTS)
        self.counter = make_step_counter(self.dt_ns)
        self.applied = np.zeros(len(ALL_JOINTS))
        self.deadline_misses = 0  # late or missing commands, per joint and step
        self.missed_steps = 0  # real-time steps some driven joint's command was late for
        self.realtime_steps = 0
        self._window_from = (0, 0)  # (realtime_steps, missed_steps) at the last diagnostics
        self.rejected = 0
        self.braked = np.zeros(len(ALL_JOINTS), bool)
        self._brake_at = np.full(len(ALL_JOINTS), np.nan)
        # the encoders and the brake are on the motor side of flexible links
        self._true_q, self._true_v = (self.physics.read_motor() if self.links == 'flexible'
                                      else self.physics.read())
        self._latest = np.zeros(len(ALL_JOINTS))
        self._latest_stamp = np.full(len(ALL_JOINTS), -1, dtype=np.int64)
        self.probe = StepProbe(len(self.driven), self.dt_ns)

        self.pub_states = self.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL)
        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK)
        self.pub_task_states = (self.create_publisher(JointState, topics.TASK_JOINT_STATES,
                                                      qos.CONTROL)
                                if self.task_state_period else None)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        n = len(ALL_JOINTS)  # published every step: serialized here, not by rclpy (cdr.py)
        self._states_cdr = JointStateWriter(ALL_JOINTS, n, n, n)
        self._publish_states = raw_publish(self.pub_states)
        self._command_readers = {j: JointEntryReader(j) for j in self.driven}
        self.command_layouts = {j: make_command_layout() for j in self.driven}  # the gate's
        self._index = {j: i for i, j in enumerate(ALL_JOINTS)}
        self._clock = ClockMsg()
        self.watch = LivelinessWatch(driven, c.lockstep_grace_s if self.clock_mode == 'lockstep'
                                     else 0.0)
        self.lost = self.watch.lost
        self.events: list[tuple[float, str, str]] = []  # (wall time, joint, what)
        self._heartbeats = {}
        self._command_callbacks = {}  # the nominal answer in C, every other in Python
        command_subs = []
        for joint in self.driven:
            self._command_callbacks[joint] = callback = make_effort_gate(
                self, joint, lambda m, j=joint: self._on_command_raw(j, m))
            command_subs.append(self.create_subscription(
                JointState, topics.effort_command(joint), callback, qos.LOOP_READER, raw=True))
            self._heartbeats[joint] = self.create_subscription(  # liveliness only, no samples
                Empty, topics.heartbeat(joint), lambda _m: None, qos.supervised(c.lease_s),
                event_callbacks=SubscriptionEventCallbacks(
                    liveliness=lambda info, j=joint: self._on_liveliness(j, info)),
                raw=True)
        # In a process of its own, under LeanExecutor: the effort commands' callbacks run in
        # Fast DDS's receive thread (receive_thread.py). In lockstep the answer that
        # completes a step steps the physics and publishes the next /joint_states there; in
        # real time the commands are filed there for the next tick. Either way no command
        # wakes this thread (the count: answers_in_receive_thread in /diagnostics).
        in_receive_thread = own_process and receive_thread_available()
        self._command_subs = dict(zip(self.driven, command_subs, strict=True))
        # The nominal step in C, or None; it replicates the rigid step only, so a flexible
        # sim steps in Python (_publish_flexible_state, FlexibleLowerBody.step).
        # It replicates the fixed base only, too: a sim on the ground steps in Python
        # (_publish_ground_state, GroundLowerBody.step).
        self._nominal_step = (make_nominal_step(self)
                              if self.links == 'rigid' and self.base == 'fixed' else None)
        if self.links == 'flexible':
            self.pub_link_states = self.create_publisher(JointState, topics.LINK_STATES,
                                                         qos.CONTROL)
            self._links_cdr = JointStateWriter(ALL_JOINTS, n, n, n)
            self._publish_state = self._publish_flexible_state
        if self.base != 'fixed':
            self._make_ground_publishers()
            self._publish_state = self._publish_ground_state
        self.receive_thread_ticks = ((ReceiveThreadCallbacks(self, command_subs),)
                                     if in_receive_thread else ())
        # Shutting the context down deletes DDS entities, which Fast DDS cannot do from
        # within a reader's callback (it hung): the executor's thread does it.
        self._done = False  # max_steps reached
        self._stop = self.create_guard_condition(self.context.try_shutdown)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.resend_s, self._on_resend, clock=wall)
        if self.clock_mode == 'realtime':
            self.create_timer(dt, self._on_realtime_tick, clock=wall)
        self.create_timer(0.5, self._publish_diagnostics, clock=wall)
        self.create_timer(0.05, self._poll_watch, clock=wall)
        gate = 'C' if all(map(in_c, self._command_callbacks.values())) else 'Python'
        where = (', in the receive thread' if self.receive_thread_ticks
                 and executor_kind() == 'lean' else '')
        self.get_logger().info(f'sim: {len(self.driven)} driven '
                               f'joint{"s" if len(self.driven) != 1 else ""}, {self.clock_mode}, '
                               f'dt={dt * 1e3:.1f} ms, rotor model {"on" if rotor else "off"}, '
                               f'{self._links_note()}'
                               f'effort commands in {gate}{where}, step in '
                               f'{"C" if self._nominal_step is not None else "Python"}')
        self.barrier.open(0)
        if self._started:
            self._publish_state()

    # --- stepping --------------------------------------------------------------------------

    @property
    def step(self) -> int:
        """The current step."""
        return self.counter.step

    @property
    def stamp_ns(self) -> int:
        """Sim time of the current step."""
        return self.counter.stamp_ns

    def _on_command_raw(self, joint: str, raw: bytes) -> None:
        """An effort command read in place (cdr.py), validated as the deserialized one."""
        reader = self._command_readers[joint]
        known = reader._known
        try:
            try:
                entry = reader.read(raw)
            finally:
                if reader._known is not known:  # a new layout: the gate's follows
                    follow(self.command_layouts[joint], reader, joint)
            cmd = effort_command_from_entry(entry, joint)
        except InvalidInputError as err:
            self.rejected += 1
            self.get_logger().warning(f'effort command rejected: {err}',
                                      throttle_duration_sec=1.0)
            return
        self._on_command(joint, cmd)

    def _on_command(self, joint: str, cmd: EffortCommand) -> None:
        self.probe.answered(cmd.stamp_ns)
        i = self._index[joint]
        self._latest[i] = cmd.effort_nm
        self._latest_stamp[i] = cmd.stamp_ns
        if self.clock_mode != 'lockstep':
            return
        answered = self.barrier.answered
        if self.barrier.offer(joint, cmd.stamp_ns, cmd.effort_nm):
            self._advance_barrier()
        elif self.barrier.answered > answered:  # a new answer: the loop is alive, not starved
            self.resend.progressed(time.monotonic())

    def _on_liveliness(self, joint: str, info) -> None:
        self._apply(joint, self.watch.changed(joint, info.alive_count > 0, time.monotonic()))

    #: Real time: a driven joint with no command this long [s, wall] after the first step is
    #: reported (it is braked meanwhile, like any joint without a fresh command).
    never_commanded_after_s = 0.5

    def _poll_watch(self) -> None:
        now = time.monotonic()
        if (self._stepping_since is not None and not self._never_commanded_reported
                and now - self._stepping_since > self.never_commanded_after_s):
            self._never_commanded_reported = True
            silent = [j for j in self.driven if self._latest_stamp[self._index[j]] < 0]
            self.never_commanded = silent
            if silent:  # e.g. a slave up on the graph that never got /joint_states
                self.get_logger().error(
                    f'sim: no effort command yet from the slaves of {silent} '
                    f'{self.never_commanded_after_s:.1f} s after the first step: braked')
        for joint in sorted(self.lost):  # in case the event of its return was lost
            if liveliness_alive_count(self._heartbeats[joint]):
                self._on_liveliness(joint, AliveCount(1))
        for joint in self.watch.poll(now):
            self._apply(joint, 'lost')

    def _apply(self, joint: str, what: str | None) -> None:
        """Act on a slave declared lost or back by the liveliness watch."""
        if what == 'lost':
            self.braked[ALL_JOINTS.index(joint)] = True
            self.events.append((time.time(), joint, 'lost'))
            self.get_logger().error(f'sim: slave of {joint} lost: damped brake on {joint}')
            self._publish_diagnostics()
            if self.clock_mode == 'lockstep' and self._started and self.barrier.exclude(joint):
                self._advance_barrier()
        elif what == 'back':
            self.braked[ALL_JOINTS.index(joint)] = False
            self.barrier.include(joint)
            self.events.append((time.time(), joint, 'back'))
            self.get_logger().info(f'sim: slave of {joint} is back')

    def _brake_torque(self, i: int) -> float:
        """The watchdog brake of joint i: damped, holding where it engaged."""
        if np.isnan(self._brake_at[i]):
            self._brake_at[i] = self._true_q[i]
        return (-self.brake_damping * self._true_v[i]
                - self.brake_stiffness * (self._true_q[i] - self._brake_at[i]))

    def _advance_barrier(self) -> None:
        """The lockstep step, once the barrier is complete."""
        self._advance(self.barrier.efforts())

    def _advance(self, efforts: np.ndarray) -> None:
        if self._nominal_step is not None and self._nominal_step(efforts):
            return  # the nominal case, this method's path in C (nominal_step.py)
        if self.braked.any():
            self._brake_at[~self.braked] = np.nan  # a brake released forgets where it engaged
            for i in np.flatnonzero(self.braked):
                efforts[i] = self._brake_torque(i)
        else:  # the loop's case: nothing braked, every brake forgets where it engaged
            self._brake_at.fill(np.nan)
        result = self.physics.step(efforts)
        self.applied[:] = result.applied_nm
        self.counter.advance()
        self.resend.progressed(time.monotonic())
        if self.max_steps and self.step >= self.max_steps:
            if not self._done:
                self._done = True
                self.get_logger().info(f'sim: {self.step} steps done')
                self.exit_code = 0
                self._stop.trigger()  # not here: this may be Fast DDS's receive thread
            return
        self.barrier.open(self.stamp_ns)
        self._publish_state()
        self.physics.prepare()  # the next step's shaping terms, while the slaves compute

    def _on_resend(self) -> None:
        if not self._started:
            if self._subscriber_count() < self.wait_for or self._missing_subscribers():
                return
            now = time.monotonic()
            self._matched_at = self._matched_at or now
            if now - self._matched_at < 0.3:  # let the other topics' discovery finish too
                return
            self._started = True
            self.resend.reset(now)  # the wait for the subscribers is no gap of the loop
            self.get_logger().info('sim: every subscriber is here, starting')
        if self.clock_mode == 'lockstep':
            now = time.monotonic()
            self._report_stall(now)
            if self.resend.due(now):
                self._publish_state()

    #: Lockstep: a step unanswered this long [s, wall] by slaves that are not lost is
    #: reported (once per stall). Lost slaves are dropped from the barrier, so this is a
    #: slave up on the graph that never answers: one that gets no /joint_states (before
    #: its first reading it is not alive either, so it is never lost).
    stall_reported_after_s = 2.0

    def _report_stall(self, now: float) -> None:
        stalled_s = self.resend.since_progress_s(now)
        if stalled_s < self.stall_reported_after_s:
            if self.stalled_on:  # answered, or no longer waited for (lost: see its error)
                self.get_logger().info(f'sim: lockstep going again at step {self.step} (it '
                                       f'had waited for {self.stalled_on})')
                self.stalled_on = []
            return
        missing = list(self.barrier.missing)
        if self.stalled_on or not missing:
            return
        self.stalled_on = missing
        absent = [j for j in missing if self._command_subs[j].get_publisher_count() == 0]
        deaf = [j for j in missing if j not in absent]
        why = []
        if absent:
            why.append(f'no slave of {absent} is on the graph (nothing publishes its effort '
                       'commands): start it')
        if deaf:
            why.append(f'the slaves of {deaf} are up but do not answer: a slave that '
                       'receives no /joint_states never answers. On one host /joint_states '
                       'is multicast on the loopback interface: LOWER_BODY_MULTICAST=0 keeps '
                       'it unicast (README)')
        self.stall_message = (
            f'sim: lockstep step {self.step} unanswered for {stalled_s:.1f} s by the slaves '
            f'of {missing} (re-sent {self.resend.resent} times in all): ' + '; '.join(why)
            + '.')
        if deaf:  # up and silent: something is wrong
            self.get_logger().error(self.stall_message)
        else:  # not started yet (as when a user starts the nodes by hand): sim time waits
            self.get_logger().warning(self.stall_message)

    def _missing_subscribers(self) -> list[str]:
        """The nodes of ``wait_for_nodes`` with no joint-states reader on the graph yet."""
        if not self.wait_for_nodes:
            return []
        topics_ = [topics.JOINT_STATES] + ([topics.TASK_JOINT_STATES]
                                           if self.pub_task_states is not None else [])
        here = {info.node_name for t in topics_
                for info in self.get_subscriptions_info_by_topic(t)}
        return [n for n in self.wait_for_nodes if n not in here]

    def _subscriber_count(self) -> int:
        """Subscribers of the joint states, on either topic."""
        count = self.pub_states.get_subscription_count()
        if self.pub_task_states is not None:
            count += self.pub_task_states.get_subscription_count()
        return count

    def _on_realtime_tick(self) -> None:
        """Wall-clock step: newest commands; late or missing ones are deadline misses."""
        if not self._started:
            return
        if self._stepping_since is None:
            self._stepping_since = time.monotonic()
        efforts = np.zeros(len(ALL_JOINTS))
        expected = self.stamp_ns
        late = 0
        for joint in self.driven:
            i = self._index[joint]
            age_s = (expected - self._latest_stamp[i]) * 1e-9
            if self._latest_stamp[i] != expected:
                late += 1
            if self._latest_stamp[i] < 0 or age_s > self.command_timeout_s or joint in self.lost:
                self.braked[i] = True
            else:
                self.braked[i] = False
                efforts[i] = self._latest[i]
        self.deadline_misses += late
        self.missed_steps += late > 0
        self.realtime_steps += 1
        self._advance(efforts)

    def _publish_state(self) -> None:
        q, v = self.physics.read()
        self._true_q[:], self._true_v[:] = q, v
        q_m, v_m = self.sensor.read(q, v)
        states = self._states_cdr.serialize(self.stamp_ns, q_m, v_m, self.applied)
        self._publish_states(states)  # the lockstep's critical path first
        self._publish_tail(states)

    def _links_note(self) -> str:
        if self.base != 'fixed':
            return (f'base {self.base} on the ground (mu={self.physics.friction:g}, standing '
                    f'height {self.physics.standing_height_m:.4f} m), ')
        if self.links != 'flexible':
            return ''
        return (f'flexible links (zeta_s={self.physics.structural_damping_ratio:g}, '
                f'{self.physics.substeps} sub-steps, max omega*h={self.physics.omega_dt():.2f}), ')

    def _publish_flexible_state(self) -> None:
        """``links: flexible``: the encoders read the motor side (θ_m in link units); the
        link side goes to ``/lower_body/link_states`` (effort: the spring torque)."""
        q_m, v_m = self.physics.read_motor()
        self._true_q[:], self._true_v[:] = q_m, v_m
        q_e, v_e = self.sensor.read(q_m, v_m)
        states = self._states_cdr.serialize(self.stamp_ns, q_e, v_e, self.applied)
        self._publish_states(states)
        q, v = self.physics.read()
        self.pub_link_states.publish(self._links_cdr.serialize(self.stamp_ns, q, v,
                                                               self.physics.spring_nm.copy()))
        self._publish_tail(states)

    def _make_ground_publishers(self) -> None:
        """``base: planarized | floating``: the IMU, the foot wrenches, the ground truth."""
        from geometry_msgs.msg import TransformStamped, WrenchStamped
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import Imu
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:  # the PyPI wheels: the state publisher's fallback (topics.md)
            TFMessage = None

        self._imu_msg, self._odom_msg = Imu(), Odometry()
        self._imu_msg.header.frame_id = 'pelvis'
        self._odom_msg.header.frame_id = 'world'
        self._odom_msg.child_frame_id = 'pelvis'
        self._wrench_msgs = {side: WrenchStamped() for side in topics.FOOT_WRENCH}
        for side, msg in self._wrench_msgs.items():
            msg.header.frame_id = f'{side}_sole'
        self._tf_msg = TransformStamped()
        self._tf_msg.header.frame_id = 'world'
        self._tf_msg.child_frame_id = 'pelvis'
        self.pub_imu = self.create_publisher(Imu, topics.IMU, qos.CONTROL)
        self.pub_wrench = {side: self.create_publisher(WrenchStamped, name, qos.CONTROL)
                           for side, name in topics.FOOT_WRENCH.items()}
        self.pub_odometry = self.create_publisher(Odometry, topics.GROUND_TRUTH_ODOMETRY,
                                                  qos.CONTROL)
        if TFMessage is not None:
            self._tf_wrap = lambda t: TFMessage(transforms=[t])
            self.pub_base_tf = self.create_publisher(TFMessage, topics.TF, qos.TF)
        else:
            self._tf_wrap = lambda t: t
            self.pub_base_tf = self.create_publisher(TransformStamped, topics.TF_FALLBACK,
                                                     qos.TF)

    def _publish_ground_state(self) -> None:
        """``base: planarized | floating``: /joint_states as on the fixed base, then the IMU,
        the foot wrenches and the ground truth of the same step (docs/walking.md)."""
        q, v = self.physics.read()
        self._true_q[:], self._true_v[:] = q, v
        q_m, v_m = self.sensor.read(q, v)
        states = self._states_cdr.serialize(self.stamp_ns, q_m, v_m, self.applied)
        self._publish_states(states)
        stamp = time_msg(self.stamp_ns)
        ph = self.physics
        imu = ph.imu()
        m = self._imu_msg
        m.header.stamp = stamp
        _quaternion(m.orientation, imu.orientation)
        _vector(m.angular_velocity, imu.angular_velocity)
        _vector(m.linear_acceleration, imu.specific_force)
        self.pub_imu.publish(m)
        for side, msg in self._wrench_msgs.items():
            w = ph.foot_wrench(side)
            msg.header.stamp = stamp
            _vector(msg.wrench.force, w.force)
            _vector(msg.wrench.torque, w.torque)
            self.pub_wrench[side].publish(msg)
        s = ph.base_state()
        o = self._odom_msg
        o.header.stamp = stamp
        _vector(o.pose.pose.position, s.position)
        _quaternion(o.pose.pose.orientation, s.orientation)
        rot_t = s.rotation.T  # nav_msgs: the twist in the child frame
        _vector(o.twist.twist.linear, rot_t @ s.linear_velocity)
        _vector(o.twist.twist.angular, rot_t @ s.angular_velocity)
        self.pub_odometry.publish(o)
        t = self._tf_msg
        t.header.stamp = stamp
        _vector(t.transform.translation, s.position)
        _quaternion(t.transform.rotation, s.orientation)
        self.pub_base_tf.publish(self._tf_wrap(t))
        self._publish_tail(states)

    def _publish_tail(self, states: bytes) -> None:
        """After /joint_states: its task-rate copy and /clock when due, the probe's time."""
        if self.pub_task_states is not None and self.step % self.task_state_period == 0:
            self.pub_task_states.publish(states)
        if self.step % self.clock_period_steps == 0:
            self._clock.clock = time_msg(self.stamp_ns)
            self.pub_clock.publish(self._clock)
        self.probe.published(self.step)

    def next_diagnostic_values(self) -> dict[str, object]:
        """What the next ``/diagnostics`` reports; in real time the steps missed since the last
        report too (``missed_steps_recent``: steps, of ``realtime_steps_recent``, for which
        some driven joint's command had not arrived by the next step), so a reader gets
        the current rate and not one diluted by, or dominated by, the start-up."""
        steps0, missed0 = self._window_from
        self._window_from = (self.realtime_steps, self.missed_steps)
        recent = self.realtime_steps - steps0
        realtime = {'realtime_steps': self.realtime_steps, 'missed_steps': self.missed_steps,
                    'realtime_steps_recent': recent,
                    'missed_steps_recent': self.missed_steps - missed0,
                    'missed_steps_recent_percent':
                        f'{100.0 * (self.missed_steps - missed0) / recent:.2f}' if recent
                        else 'nan'} if self.clock_mode == 'realtime' else {}
        return {'step': self.step, 'sim_time_s': f'{self.stamp_ns * 1e-9:.3f}',
                'lost_slaves': ','.join(sorted(self.lost)),
                'deadline_misses': self.deadline_misses, **realtime,
                'rejected_commands': self.rejected,
                'ignored_answers': self.barrier.ignored, 'resent_steps': self.resend.resent,
                'waiting_for': ','.join(self.barrier.missing),
                'braked_joints': ','.join(j for j, b in zip(ALL_JOINTS, self.braked) if b),
                'answers_in_receive_thread': sum(r.counts['called']
                                                 for r in self.receive_thread_ticks),
                **self.probe.values()}

    def _publish_diagnostics(self) -> None:
        values = self.next_diagnostic_values()
        status = DiagnosticStatus(level=DiagnosticStatus.ERROR if self.lost else
                                  DiagnosticStatus.OK, name='lower_body_sim',
                                  hardware_id='pybullet', message=self.clock_mode,
                                  values=[KeyValue(key=k, value=str(x))
                                          for k, x in values.items()])
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = time_msg(self.stamp_ns)
        self.pub_diag.publish(arr)

    def close_outputs(self) -> None:
        """The probe's file and pybullet, before the node's DDS teardown (idempotent); the
        receive thread stops stepping first."""
        for receiver in getattr(self, 'receive_thread_ticks', ()):
            receiver.detach(deliver=False)
        if self.probe_output:
            self.probe.save(self.probe_output)
            self.probe_output = None
        self.physics.close()

    def destroy_node(self):
        self.close_outputs()
        return super().destroy_node()


def _vector(msg, values) -> None:
    """Fill a geometry_msgs Vector3 or Point from three numbers."""
    msg.x, msg.y, msg.z = (float(x) for x in values)


def _quaternion(msg, xyzw) -> None:
    msg.x, msg.y, msg.z, msg.w = (float(x) for x in xyzw)


def main(args: list[str] | None = None) -> int:
    """Console entry point (``ros2 run lower_body_sim sim``)."""
    return run_node('sim', lambda: SimNode(own_process=True), args)


if __name__ == '__main__':
    sys.exit(main())
