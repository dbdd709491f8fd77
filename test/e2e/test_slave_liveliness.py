"""A slave is up (asserts its liveliness) only once it hears the actuator side."""
from __future__ import annotations

import time

import pytest
import rclpy
import rclpy.executors
from joint_slave.node import SlaveNode
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_runtime import qos
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

pytestmark = [pytest.mark.dds, pytest.mark.realtime]
JOINT = 'right_knee_pitch'


def test_no_liveliness_before_the_first_reading_then_alive():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        slave = SlaveNode(context=context, parameter_overrides=[
            Parameter('joint', value=JOINT), Parameter('clock_mode', value='realtime')])
        peer = rclpy.create_node('fake_sim_and_master', context=context)
        states = peer.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL)
        alive = []
        heartbeat = peer.create_subscription(
            Empty, topics.heartbeat(JOINT), lambda _m: None,
            qos.supervised(slave.settings.lease_s),
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=lambda info: alive.append(info.alive_count)))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        for node in (slave, peer):
            executor.add_node(node)

        def spin(seconds, publish):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                if publish:
                    msg = JointState(name=list(ALL_JOINTS), position=[0.0] * len(ALL_JOINTS),
                                     velocity=[0.0] * len(ALL_JOINTS))
                    states.publish(msg)
                executor.spin_once(timeout_sec=0.005)

        deadline = time.monotonic() + 10
        while heartbeat.get_publisher_count() == 0 and time.monotonic() < deadline:
            spin(0.05, publish=False)
        spin(0.5, publish=False)  # ten leases without a reading
        assert alive == [] and slave.ticks == 0
        spin(0.5, publish=True)
        assert slave.ticks > 0 and alive[:1] == [1]
        executor.shutdown()
    finally:
        context.try_shutdown()
