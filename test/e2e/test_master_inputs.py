"""A real master node keeps commanding from the real joint states whatever else arrives.

One joint state stamped far in the future (sec = 2^31 - 1) among the sim's must be refused
and counted, never latched: the master keeps ticking on the real states and sending their
set-points, and says so on /diagnostics. A trajectory it refuses is reported there too,
with the reason. The master runs in-process, fed by a stand-in sim that steps like the
real one: in lockstep never past the set-points already sent, in real time on the wall
clock.
"""
from __future__ import annotations

import time

import pytest
import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray
from lower_body_master.node import MasterNode
from lower_body_master.rejections import FUTURE_STAMPS, TRAJECTORIES
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_runtime import qos
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

pytestmark = pytest.mark.dds
JOINT = 'right_knee_pitch'
MS = 1_000_000
FAR_SEC = 2**31 - 1
DEADLINE_S = 60.0  # generous: the conditions are polled, never timed


def joint_state(stamp_ns: int) -> JointState:
    msg = JointState(name=list(ALL_JOINTS), position=[0.0] * len(ALL_JOINTS),
                     velocity=[0.0] * len(ALL_JOINTS))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


class Bench:
    """A master on one joint, a stand-in sim, a stand-in slave's set-point reader, an
    intruder and a /diagnostics reader, spun by one executor."""

    def __init__(self, clock_mode: str):
        self.lockstep = clock_mode == 'lockstep'
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.master = MasterNode(context=self.context, parameter_overrides=[
            Parameter('joints', value=[JOINT]), Parameter('clock_mode', value=clock_mode),
            Parameter('task', value='hold')])
        self.peer = rclpy.create_node('input_bench', context=self.context)
        self.states = self.peer.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL)
        self.intruder = self.peer.create_publisher(JointState, topics.JOINT_STATES,
                                                   qos.CONTROL)
        self.trajectories = self.peer.create_publisher(JointTrajectory,
                                                       topics.JOINT_TRAJECTORY, qos.TRAJECTORY)
        self.setpoint_stamps: list[int] = []
        lease = self.master.settings.lease_s
        self.peer.create_subscription(
            JointTrajectory, topics.setpoint(JOINT),
            lambda m: self.setpoint_stamps.append(
                m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec),
            qos.setpoint_reader(lease, self.lockstep))
        self.diagnostics: list[dict[str, str]] = []
        self.peer.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag,
                                      qos.DIAGNOSTICS)
        for node in (self.master, self.peer):
            self.executor.add_node(node)
        self.step = 0
        self._t0 = time.monotonic()

    def _on_diag(self, arr: DiagnosticArray) -> None:
        for status in arr.status:
            if status.name == 'lower_body_master':
                self.diagnostics.append({kv.key: kv.value for kv in status.values})

    def _may_step(self) -> bool:
        """Lockstep: the sim waits until the step is covered by a set-point sent (the slaves
        wait for it); real time: a step per millisecond of wall time."""
        if not self.lockstep:
            return (self.step + 1) * 0.001 <= time.monotonic() - self._t0
        sent = self.master.ticker.next_plan_ns
        return self.step == 0 or (sent is not None and (self.step + 1) * MS <= sent)

    def run_until(self, done, what: str, stepping: bool = True) -> None:
        """Step the stand-in sim (unless not ``stepping``) and spin until ``done()``."""
        deadline = time.monotonic() + DEADLINE_S
        while not done():
            assert time.monotonic() < deadline, f'not within {DEADLINE_S} s: {what}'
            if stepping and self._may_step():
                self.step += 1
                self.states.publish(joint_state(self.step * MS))
            self.executor.spin_once(timeout_sec=0.001)

    def close(self) -> None:
        self.executor.shutdown()
        self.master.destroy_node()
        self.peer.destroy_node()
        self.context.try_shutdown()


@pytest.fixture(params=['lockstep', 'realtime'])
def bench(request):
    b = Bench(request.param)
    yield b
    b.close()


def test_a_future_stamped_state_is_refused_and_the_master_keeps_commanding(bench):
    master = bench.master
    bench.run_until(lambda: len(bench.setpoint_stamps) >= 20, 'set-points before the intruder')
    injected_at = bench.step * MS
    bench.intruder.publish(joint_state(FAR_SEC * 1_000_000_000))
    # the sim pauses meanwhile: in real time the master reads the newest state only
    bench.run_until(lambda: master.rejections.counts[FUTURE_STAMPS] >= 1,
                    'the future-stamped state refused', stepping=False)
    ticks, sent = master.ticks, len(bench.setpoint_stamps)
    # the master keeps ticking on the real states and their set-points keep coming
    bench.run_until(lambda: len(bench.setpoint_stamps) >= sent + 40,
                    'set-points after the intruder')
    after = bench.setpoint_stamps[sent:]
    assert master.ticks >= ticks + 20
    assert all(s < 3600 * 1_000_000_000 for s in after), 'a set-point for the intruder\'s time'
    assert after == sorted(after) and after[-1] > injected_at + 100 * MS
    assert master.ticker.last_tick_ns <= bench.step * MS  # the tick is a real state's
    assert master.rejections.counts[FUTURE_STAMPS] == 1 and master.ticker.grid_restarts == 0
    bench.run_until(lambda: bench.diagnostics
                    and bench.diagnostics[-1]['rejected_future_stamps'] == '1',
                    'the refusal on /diagnostics')
    assert str(FAR_SEC) in bench.diagnostics[-1]['last_rejected_future_stamps']


def test_a_refused_trajectory_is_reported_on_diagnostics_with_its_reason(bench):
    master = bench.master
    bench.run_until(lambda: master.ticks > 0, 'a first tick')
    bad = JointTrajectory(joint_names=['left_knee_pitch'],  # not driven by this master
                          points=[JointTrajectoryPoint(positions=[0.1])])
    bad.points[0].time_from_start.sec = 1
    bench.trajectories.publish(bad)
    bench.run_until(lambda: bench.diagnostics
                    and bench.diagnostics[-1]['rejected_trajectories'] == '1',
                    'the refused trajectory on /diagnostics')
    last = bench.diagnostics[-1]['last_rejected_trajectories']
    assert last.startswith('trajectory rejected: ') and 'left_knee_pitch' in last
    assert master.rejections.counts[TRAJECTORIES] == 1
