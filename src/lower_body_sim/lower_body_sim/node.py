"""The sim node: pybullet standing in for the hardware (the only node that knows it is a sim).

Lockstep: publish ``/joint_states`` and ``/clock`` for step k, wait for every driven joint's
effort command stamped k, apply them for one physics step, repeat. Real-time: a wall-clock
timer steps physics with the newest commands and counts late ones as deadline misses.
Joints nobody drives are held still by pybullet's own position motors.

Watchdog (the hardware's own): a joint whose slave is lost (its effort-command liveliness
lapses: killed, frozen or hung) or, in real time, whose newest command is older than
``command_timeout_s`` gets a damped brake −b·q̇ (``brakes.py``), never its last torque
forever. In lockstep the barrier stops waiting for a lost slave and takes it back when it
returns. This module wires the parts together; the parts live in their own modules.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from lower_body_msgs_py import topics
from lower_body_msgs_py.cdr import JointEntryReader, JointStateWriter
from lower_body_msgs_py.conversions import effort_command_from_entry, time_msg
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.values import EffortCommand
from lower_body_runtime import qos, scheduling
from lower_body_runtime.executor import executor_kind, liveliness_alive_count, raw_publish
from lower_body_runtime.node_process import run_node
from lower_body_runtime.receive_thread import ReceiveThreadCallbacks
from lower_body_runtime.receive_thread import available as receive_thread_available
from lower_body_runtime.senders import SenderGuard
from lower_body_runtime.supervision import AliveCount, LivelinessWatch
from lower_body_sim import diagnostics, graph_wait
from lower_body_sim.body import make_body
from lower_body_sim.brakes import apply_brakes
from lower_body_sim.command_layout import follow, make_command_layout
from lower_body_sim.config import declare_and_load
from lower_body_sim.describe import body_note, start_line
from lower_body_sim.effort_gate import in_c, make_effort_gate
from lower_body_sim.lockstep import ResendBackoff, make_step_barrier
from lower_body_sim.nominal_step import make_nominal_step
from lower_body_sim.probe import StepProbe
from lower_body_sim.realtime import newest_commands
from lower_body_sim.stall import stall_message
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
        self.clock_mode, self.links, self.base = c.clock_mode, c.links, c.base
        scheduling.apply_from_parameter(self, realtime=self.clock_mode == 'realtime')
        self.clock_period_steps, self.task_state_period = (c.clock_period_steps,
                                                           c.task_state_period_steps)
        self.resend = ResendBackoff(c.resend_period_s, c.resend_max_s, time.monotonic())
        self.max_steps, self.command_timeout_s = c.max_steps, c.command_timeout_s
        self.brake_damping, self.brake_stiffness = (c.brake_damping_nm_s_rad,
                                                    c.brake_stiffness_nm_rad)
        self.wait_for, self.wait_for_nodes = c.wait_for_subscribers, list(c.wait_for_nodes)
        self._started = self.wait_for == 0 and not self.wait_for_nodes
        self.probe_output = c.probe_output
        self._matched_at: float | None = None
        self._stepping_since: float | None = None  # wall time of the first real-time step
        self.never_commanded: list[str] = []  # reported once, see never_commanded_after_s
        self._never_commanded_reported = False
        self.stalled_on: list[str] = []  # lockstep: the joints of a reported stall, if any
        self.stall_message = ''  # and what it said
        self.dt_ns = round(c.dt_s * 1e9)
        self.physics, self.sensor = make_body(c)
        self.joint_names = joints = c.robot.all_joints
        n = len(joints)
        self.driven = tuple(c.driven)
        # The loop's state, which the C gate and the C step work on too (loop_state.py):
        # typed objects (the barrier, the step counter, the probe's ring, the physics'
        # cache, the commands' layouts) and arrays that they hold as buffers for their
        # life. So this node never rebinds applied, braked, _brake_at, _true_q, _true_v,
        # _latest or _latest_stamp: it writes them in place (test_nominal_step.py checks).
        self.barrier = make_step_barrier(self.driven, joints)
        self.counter = make_step_counter(self.dt_ns)
        self.probe = StepProbe(len(self.driven), self.dt_ns)
        self.applied, self.braked = np.zeros(n), np.zeros(n, bool)
        self._brake_at = np.full(n, np.nan)
        # the encoders and the brake are on the motor side of flexible links
        self._true_q, self._true_v = (self.physics.read_motor() if self.links == 'flexible'
                                      else self.physics.read())
        self._latest, self._latest_stamp = np.zeros(n), np.full(n, -1, dtype=np.int64)
        self.deadline_misses = 0  # late or missing commands, per joint and step
        self.missed_steps = 0  # real-time steps some driven joint's command was late for
        self.realtime_steps = 0
        self._window_from = (0, 0)  # (realtime_steps, missed_steps) at the last diagnostics
        self.rejected = 0
        self._make_outputs()
        self._command_readers = {j: JointEntryReader(j) for j in self.driven}
        self.command_layouts = {j: make_command_layout() for j in self.driven}  # the gate's
        self._index = {j: i for i, j in enumerate(joints)}
        self.watch = LivelinessWatch(self.driven, c.lockstep_grace_s
                                     if self.clock_mode == 'lockstep' else 0.0)
        self.lost = self.watch.lost
        self.events: list[tuple[float, str, str]] = []  # (wall time, joint, what)
        self._make_inputs(c.lease_s)
        # The nominal step in C, or None; it replicates the rigid step on the fixed base
        # only: flexible links and a sim on the ground step in Python.
        self._nominal_step = (make_nominal_step(self)
                              if self.links == 'rigid' and self.base == 'fixed' else None)
        # In a process of its own, under LeanExecutor, the commands' callbacks run in Fast
        # DDS's receive thread (receive_thread.py): the answer that completes a lockstep
        # step steps the physics and publishes the next /joint_states there; in real time
        # the commands are filed there for the next tick (the count:
        # answers_in_receive_thread in /diagnostics).
        self.receive_thread_ticks = (
            (ReceiveThreadCallbacks(self, list(self._command_subs.values())),)
            if own_process and receive_thread_available() else ())
        # Shutting the context down deletes DDS entities, which Fast DDS cannot do from
        # within a reader's callback (it hung): the executor's thread does it.
        self._done = False  # max_steps reached
        self._stop = self.create_guard_condition(self.context.try_shutdown)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(c.resend_period_s, self._on_resend, clock=wall)
        if self.clock_mode == 'realtime':
            self.create_timer(c.dt_s, self._on_realtime_tick, clock=wall)
        self.create_timer(0.5, self._publish_diagnostics, clock=wall)
        self.create_timer(0.05, self._poll_watch, clock=wall)
        self.get_logger().info(start_line(
            len(self.driven), self.clock_mode, c.dt_s, c.rotor_model,
            body_note(self.physics, self.base, self.links),
            all(map(in_c, self._command_callbacks.values())),
            bool(self.receive_thread_ticks) and executor_kind() == 'lean',
            self._nominal_step is not None))
        self.barrier.open(0)
        if self._started:
            self._publish_state()

    def _make_outputs(self) -> None:
        """The publishers; /joint_states serialized here, not by rclpy (cdr.py)."""
        n = len(self.joint_names)
        self.pub_states = self.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL)
        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK)
        self.pub_task_states = (self.create_publisher(JointState, topics.TASK_JOINT_STATES,
                                                      qos.CONTROL)
                                if self.task_state_period else None)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        self._states_cdr = JointStateWriter(self.joint_names, n, n, n)
        self._publish_states = raw_publish(self.pub_states)
        self._clock = ClockMsg()
        if self.links == 'flexible':
            self.pub_link_states = self.create_publisher(JointState, topics.LINK_STATES,
                                                         qos.CONTROL)
            self._links_cdr = JointStateWriter(self.joint_names, n, n, n)
            self._publish_state = self._publish_flexible_state
        if self.base != 'fixed':
            from lower_body_sim.ground_outputs import GroundOutputs  # its messages' packages
            self._ground = GroundOutputs(self)
            self.pub_base_tf = self._ground.pub_base_tf
            self._publish_state = self._publish_ground_state

    def _make_inputs(self, lease_s: float) -> None:
        """Each driven joint's effort commands (the nominal answer in C, every other in
        Python) and its slave's liveliness."""
        self._heartbeats, self._command_callbacks, self._command_subs = {}, {}, {}
        # each joint's commands only from its slave's writer (senders.py)
        self.senders = SenderGuard(self, 'sim')
        slave_format = self.settings.slave_name_format
        for joint in self.driven:
            self._command_callbacks[joint] = callback = make_effort_gate(
                self, joint, lambda m, j=joint: self._on_command_raw(j, m))
            self._command_subs[joint] = self.create_subscription(
                JointState, topics.effort_command(joint), callback, qos.LOOP_READER, raw=True)
            if slave_format:
                self.senders.restrict(self._command_subs[joint],
                                      [slave_format.format(joint=joint)])
            self._heartbeats[joint] = self.create_subscription(  # liveliness only, no samples
                Empty, topics.heartbeat(joint), lambda _m: None, qos.supervised(lease_s),
                event_callbacks=SubscriptionEventCallbacks(
                    liveliness=lambda info, j=joint: self._on_liveliness(j, info)),
                raw=True)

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
        if cmd.stamp_ns > self.stamp_ns:  # no slave answers a step before it is published
            self.rejected += 1
            self.get_logger().warning(
                f'effort command for {joint} stamped {(cmd.stamp_ns - self.stamp_ns) * 1e-9:.3g}'
                f' s after the current step rejected', throttle_duration_sec=1.0)
            return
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
            self.braked[self._index[joint]] = True
            self.events.append((time.time(), joint, 'lost'))
            self.get_logger().error(f'sim: slave of {joint} lost: damped brake on {joint}')
            self._publish_diagnostics()
            if self.clock_mode == 'lockstep' and self._started and self.barrier.exclude(joint):
                self._advance_barrier()
        elif what == 'back':
            self.braked[self._index[joint]] = False
            self.barrier.include(joint)
            self.events.append((time.time(), joint, 'back'))
            self.get_logger().info(f'sim: slave of {joint} is back')

    def _advance_barrier(self) -> None:
        """The lockstep step, once the barrier is complete."""
        self._advance(self.barrier.efforts())

    def _advance(self, efforts: np.ndarray) -> None:
        if self._nominal_step is not None and self._nominal_step(efforts):
            return  # the nominal case, this method's path in C (nominal_step.py)
        apply_brakes(efforts, self.braked, self._brake_at, self._true_q, self._true_v,
                     self.brake_damping, self.brake_stiffness)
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
            if (graph_wait.reader_count((self.pub_states, self.pub_task_states))
                    < self.wait_for or self._missing_subscribers()):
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
        self.stall_message, deaf = stall_message(self.step, stalled_s, missing, absent,
                                                 self.resend.resent)
        if deaf:  # up and silent: something is wrong
            self.get_logger().error(self.stall_message)
        else:  # not started yet (as when a user starts the nodes by hand): sim time waits
            self.get_logger().warning(self.stall_message)

    def _missing_subscribers(self) -> list[str]:
        """The nodes of ``wait_for_nodes`` with no joint-states reader on the graph yet."""
        return graph_wait.missing_nodes(self, self.wait_for_nodes,
                                        self.pub_task_states is not None)

    def _on_realtime_tick(self) -> None:
        """Wall-clock step: newest commands; late or missing ones are deadline misses."""
        if not self._started:
            return
        if self._stepping_since is None:
            self._stepping_since = time.monotonic()
        efforts, late = newest_commands(self.driven, self._index, self.lost, self._latest,
                                        self._latest_stamp, self.braked, self.stamp_ns,
                                        self.command_timeout_s)
        self.deadline_misses += late
        self.missed_steps += late > 0
        self.realtime_steps += 1
        self._advance(efforts)

    # --- publishing ------------------------------------------------------------------------

    def _publish_state(self) -> None:
        q, v = self.physics.read()
        self._true_q[:], self._true_v[:] = q, v
        q_m, v_m = self.sensor.read(q, v)
        states = self._states_cdr.serialize(self.stamp_ns, q_m, v_m, self.applied)
        self._publish_states(states)  # the lockstep's critical path first
        self._publish_tail(states)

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

    def _publish_ground_state(self) -> None:
        """``base: planarized | floating``: /joint_states as on the fixed base, then the IMU,
        the foot wrenches and the ground truth of the same step (ground_outputs.py)."""
        q, v = self.physics.read()
        self._true_q[:], self._true_v[:] = q, v
        q_m, v_m = self.sensor.read(q, v)
        states = self._states_cdr.serialize(self.stamp_ns, q_m, v_m, self.applied)
        self._publish_states(states)
        self._ground.publish(self.stamp_ns, self.physics)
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
        """What the next ``/diagnostics`` reports (``diagnostics.py``); in real time the
        steps missed since the last report too."""
        realtime = (diagnostics.realtime_window(self.realtime_steps, self.missed_steps,
                                                self._window_from)
                    if self.clock_mode == 'realtime' else {})
        self._window_from = (self.realtime_steps, self.missed_steps)
        return diagnostics.sim_values(self, realtime)

    def _publish_diagnostics(self) -> None:
        self.pub_diag.publish(diagnostics.diagnostic_array(
            self.next_diagnostic_values(), bool(self.lost) or self.senders.error,
            self.clock_mode, self.stamp_ns))

    def close_outputs(self) -> None:
        """The probe's file and pybullet, before the node's DDS teardown (idempotent); the
        receive thread stops stepping first."""
        for receiver in getattr(self, 'receive_thread_ticks', ()):
            receiver.detach(deliver=False)
        if hasattr(self, 'senders'):
            self.senders.close()
        if self.probe_output:
            self.probe.save(self.probe_output)
            self.probe_output = None
        self.physics.close()

    def destroy_node(self):
        self.close_outputs()
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console entry point (``ros2 run lower_body_sim sim``)."""
    return run_node('sim', lambda: SimNode(own_process=True), args)


if __name__ == '__main__':
    sys.exit(main())
