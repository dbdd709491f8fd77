"""When the master starts its task.

In real time the sim's clock runs whatever the graph does, so a task started before every
slave is up would run with some joints not following. The master waits until each slave
subscribes to its set-points and asserts its liveliness. In lockstep the barrier holds the
sim instead, and the task starts at the first joint state, so the start never depends on
how long discovery took (two runs stay bit-identical).
"""
from __future__ import annotations

import re
import time

import pytest
import rclpy
import rclpy.executors
from lower_body_master.node import MasterNode
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_runtime import qos
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty
from trajectory_msgs.msg import JointTrajectory

pytestmark = [pytest.mark.dds, pytest.mark.realtime]
JOINT = 'right_knee_pitch'


class Graph:
    """A master on one joint, fed with joint states by hand (a stand-in for the sim)."""

    def __init__(self, clock_mode: str, lease_s: float | None = None):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        overrides = [Parameter('joints', value=[JOINT]), Parameter('clock_mode', value=clock_mode)]
        if lease_s is not None:  # the stand-in slave's too (add_slave)
            overrides.append(Parameter('liveliness_lease_s', value=lease_s))
        self.master = MasterNode(context=self.context, parameter_overrides=overrides)
        self.sim = rclpy.create_node('fake_sim', context=self.context)
        self.states = self.sim.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL)
        for node in (self.master, self.sim):
            self.executor.add_node(node)
        self.step = 0

    def run(self, seconds: float, slave=None) -> None:
        """Publish a joint state per millisecond of sim time and spin for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.step += 1
            msg = JointState(name=list(ALL_JOINTS), position=[0.0] * len(ALL_JOINTS),
                             velocity=[0.0] * len(ALL_JOINTS))
            msg.header.stamp.sec, ns = divmod(self.step * 1_000_000, 1_000_000_000)
            msg.header.stamp.nanosec = ns
            self.states.publish(msg)
            if slave is not None:
                slave.assert_liveliness()
            self.executor.spin_once(timeout_sec=0.001)

    def add_slave(self):
        """A stand-in slave: subscribed to its set-points, asserting its liveliness."""
        node = rclpy.create_node(f'{JOINT}_slave', context=self.context)
        lease = self.master.settings.lease_s
        self.received = []
        node.create_subscription(JointTrajectory, topics.setpoint(JOINT), self.received.append,
                                 qos.setpoint_reader(
                                     lease, self.master.settings.clock_mode == 'lockstep'))
        heartbeat = node.create_publisher(Empty, topics.heartbeat(JOINT), qos.supervised(lease))
        self.executor.add_node(node)
        return heartbeat

    def close(self) -> None:
        self.executor.shutdown()
        self.context.try_shutdown()


@pytest.fixture
def realtime(request):
    graph = Graph('realtime', lease_s=getattr(request, 'param', None))
    yield graph
    graph.close()


@pytest.fixture
def lockstep():
    graph = Graph('lockstep')
    yield graph
    graph.close()


# A lease (the master's and the stand-in slave's) that a busy machine does not let lapse
# between two assertions: the last line checks that no slave was lost.
@pytest.mark.parametrize('realtime', [1.0], indirect=True)
def test_realtime_task_waits_until_every_slave_is_up(realtime):
    realtime.run(1.5)
    assert realtime.master.ticks > 10          # ticking: set-points of the standing posture
    assert realtime.master.planner.task_name == 'hold'  # the measured posture, no task
    heartbeat = realtime.add_slave()
    came_up_at_ns = realtime.step * 1_000_000
    deadline = time.monotonic() + 10
    while realtime.master.planner.task_name != 'paper' and time.monotonic() < deadline:
        realtime.run(0.1, slave=heartbeat)
    assert realtime.master.planner.task_name == 'paper'
    assert realtime.master.planner.task_start_ns >= came_up_at_ns
    assert not realtime.master.lost and not realtime.master._braked


def test_lockstep_task_starts_at_the_first_joint_state(lockstep):
    lockstep.run(0.5)
    assert lockstep.master.planner.task_name == 'paper'
    assert lockstep.master.planner.task_start_ns == 1_000_000


def test_lockstep_diagnostics_carry_the_time_of_the_states_not_the_wall_clock(lockstep):
    """The master does not read /clock: its time is the stamp of its last task tick."""
    lockstep.run(0.3)
    master = lockstep.master
    assert not master.get_parameter('use_sim_time').value and master.ticks > 0
    sent = []
    master.pub_diag.publish = sent.append
    master._publish_diagnostics()
    stamp = sent[0].header.stamp
    assert stamp.sec * 1_000_000_000 + stamp.nanosec == master._last_tick_ns
    assert 0 < master._last_tick_ns <= lockstep.step * 1_000_000


def test_realtime_a_slave_never_seen_alive_holds_the_task_and_the_master_says_why(realtime):
    """The slave subscribes to its set-points but its liveliness does not reach the master
    (here: it never asserts). The task waits, and the master's reason names a matched
    heartbeat writer whose liveliness was not seen; once it arrives the task starts."""
    heartbeat = realtime.add_slave()
    realtime.run(2.5)  # subscribed, silent
    assert realtime.master.planner.task_name == 'hold'
    # (an earlier test's slave on this domain may still be in the graph: 1 or more)
    reasons = realtime.master._slaves_not_up()
    assert list(reasons) == [JOINT] and re.fullmatch(
        r'liveliness not seen yet \(heartbeat writers: [1-9]\d* matched, [1-9]\d* in the '
        r'graph\)', reasons[JOINT]), reasons
    deadline = time.monotonic() + 10
    while realtime.master.planner.task_name != 'paper' and time.monotonic() < deadline:
        realtime.run(0.1, slave=heartbeat)
    assert realtime.master.planner.task_name == 'paper'
