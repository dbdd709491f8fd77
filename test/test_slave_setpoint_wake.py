"""A slave's set-points do not wake it, except while a lockstep tick waits for one.

The master sends set-points periods ahead, so a slave files them when the next
/joint_states wakes it (``runtime.set_lazy``). A lockstep tick whose set-point is due
waits for it: then its arrival must wake the slave at once, not at the next cold poll or
the sim's re-send.
"""
from __future__ import annotations

import time

import pytest
import rclpy
from builtin_interfaces.msg import Time
from joint_slave.node import SlaveNode
from lower_body_msgs_py import qos, runtime, topics
from lower_body_msgs_py.conversions import setpoint_msg
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import Setpoint
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

pytestmark = pytest.mark.dds
JOINT = 'right_hip_pitch'
STEP_NS = 1_000_000


def _states(t_ns: int) -> JointState:
    msg = JointState(name=list(ALL_JOINTS), position=[0.0] * len(ALL_JOINTS),
                     velocity=[0.0] * len(ALL_JOINTS))
    msg.header.stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
    return msg


def test_a_waiting_lockstep_tick_is_woken_by_its_set_point_and_later_ones_are_filed():
    context = rclpy.Context()
    rclpy.init(context=context)
    slave = SlaveNode(context=context, parameter_overrides=[
        Parameter('joint', value=JOINT), Parameter('lockstep_wait_timeout_s', value=10.0)])
    peer = rclpy.create_node('fake_sim_and_master', context=context)
    executor = runtime.LeanExecutor(context=context)
    executor.cold_period_s = 2.0  # no cold poll serves anything within this test's bounds
    try:
        states = peer.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL)
        setpoints = peer.create_publisher(JointTrajectory, topics.setpoint(JOINT),
                                          qos.supervised(slave.settings.lease_s))
        answers = []
        peer.create_subscription(JointState, topics.effort_command(JOINT), answers.append,
                                 qos.CONTROL)
        for node in (slave, peer):
            executor.add_node(node)
        end = time.monotonic() + 10
        while (states.get_subscription_count() == 0 or setpoints.get_subscription_count() == 0
               or slave.pub_effort.get_subscription_count() == 0) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

        def spin_until(done, seconds):
            stop = time.monotonic() + seconds
            while not done() and time.monotonic() < stop:
                executor.spin_once(timeout_sec=0.005)
            return done()

        # Step 0 arrives before any set-point: the tick waits, and the reader is eager.
        states.publish(_states(0))
        assert spin_until(lambda: slave._reading is not None, 5.0)
        assert not answers and slave._woken_by_setpoints
        assert setpoints.get_subscription_count() == 1
        t0 = time.monotonic()
        setpoints.publish(setpoint_msg(JOINT, Setpoint(0, 0.0, 0.0, 0.0, 0.0, 50 * STEP_NS)))
        assert spin_until(lambda: answers, 1.0), 'the set-point did not wake the waiting tick'
        assert time.monotonic() - t0 < 0.5
        # Ticking: set-points no longer wake the slave, the next step's states file them.
        assert not slave._woken_by_setpoints
        assert slave._setpoint_sub.handle.pointer not in executor._hot_wait_ptrs
        setpoints.publish(setpoint_msg(JOINT, Setpoint(STEP_NS, 0.1, 0.0, 0.0, 0.0,
                                                       50 * STEP_NS)))
        states.publish(_states(STEP_NS))
        assert spin_until(lambda: len(answers) == 2, 1.0)
        assert [sp.stamp_ns for sp in slave._setpoints.items] == [0, STEP_NS]
    finally:
        executor.shutdown()
        slave.destroy_node()
        peer.destroy_node()
        context.try_shutdown()
