"""The sim node in process: when it starts stepping, what it reports about its slaves."""
from __future__ import annotations

import time

import pytest
import rclpy
import rclpy.executors
from lower_body_msgs_py import qos, topics
from lower_body_sim.node import SimNode
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.dds
DRIVEN = ['right_hip_pitch', 'right_knee_pitch']


@pytest.mark.parametrize('commanding', [[], ['right_hip_pitch'], DRIVEN])
def test_real_time_reports_the_joints_whose_slave_never_commanded(commanding):
    """Half a second after its first step the sim names the driven joints without a single
    effort command (a slave up on the graph whose /joint_states never arrive: seen at
    start), once; those joints are braked meanwhile."""
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []
    try:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('joints', value=DRIVEN), Parameter('clock_mode', value='realtime')])
        slave = rclpy.create_node('fake_slaves', context=context)
        nodes += [sim, slave]
        pubs = {j: slave.create_publisher(JointState, topics.effort_command(j), qos.CONTROL)
                for j in commanding}
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        for node in (sim, slave):
            executor.add_node(node)
        end = time.monotonic() + 2.0
        while time.monotonic() < end and not sim._never_commanded_reported:
            for j, pub in pubs.items():
                msg = JointState(name=[j], effort=[0.0])
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sim.stamp_ns, 10**9)
                pub.publish(msg)
            executor.spin_once(timeout_sec=0.001)
        assert sim._never_commanded_reported
        silent = [j for j in DRIVEN if j not in commanding]
        assert sim.never_commanded == silent
        assert [bool(sim.braked[sim._index[j]]) for j in silent] == [True] * len(silent)
        executor.shutdown()
    finally:
        for node in nodes:  # a node left to the garbage collector stays on the graph: a
            node.destroy_node()  # later test (test_cli) once counted this sim's publisher
        context.try_shutdown()


def test_lockstep_start_waits_for_the_named_subscribers_not_for_a_count():
    """A reader left by another node (a killed slave's, until its lease ends) makes up the
    count but not the name of the slave still missing: step 0 waits for that one."""
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []
    try:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('joints', value=DRIVEN), Parameter('wait_for_subscribers', value=1),
            Parameter('wait_for_nodes', value=['right_hip_pitch_slave'])])
        stranger = rclpy.create_node('a_killed_slave', context=context)
        nodes += [sim, stranger]
        stranger.create_subscription(JointState, topics.JOINT_STATES, lambda _m: None, qos.CONTROL)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)

        def spin(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.005)

        spin(1.0)  # the count (1) is met from the start; the name is not
        assert not sim._started and sim._missing_subscribers() == ['right_hip_pitch_slave']
        slave = rclpy.create_node('right_hip_pitch_slave', context=context)
        nodes.append(slave)
        slave.create_subscription(JointState, topics.JOINT_STATES, lambda _m: None, qos.CONTROL)
        executor.add_node(slave)
        spin(1.0)
        assert sim._started and sim._missing_subscribers() == []
        executor.shutdown()
    finally:
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
