"""A node standing in for the sim and the master of one slave, for the slave's tests."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import rclpy
from builtin_interfaces.msg import Time
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_runtime import qos
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

#: The peer's node name, and the slave parameters that take its messages (senders.py).
PEER_NAME = 'fake_sim_and_master'
PEER_WRITERS = [Parameter('sim_node_name', value=PEER_NAME),
                Parameter('master_node_name', value=PEER_NAME)]


@dataclass
class SlavePeer:
    """/joint_states and the slave's set-points to publish, its effort answers received."""

    node: Node
    states: object
    setpoints: object
    answers: list = field(default_factory=list)


def sim_and_master_of(slave, executor) -> SlavePeer:
    """The peer of ``slave`` (a ``SlaveNode`` built with :data:`PEER_WRITERS`), both added to
    ``executor``, spun until the slave reads both streams, knows the peer's writers (a
    writer's first samples are dropped until the graph names it: senders.py) and the peer
    reads the slave's effort commands."""
    node = rclpy.create_node(PEER_NAME, context=slave.context)
    peer = SlavePeer(node,
                     node.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL),
                     node.create_publisher(JointTrajectory, topics.setpoint(slave.joint),
                                           qos.setpoint_writer(slave.settings.lease_s,
                                                               slave.lockstep)))
    node.create_subscription(JointState, topics.effort_command(slave.joint),
                             peer.answers.append, qos.CONTROL)
    for n in (slave, node):
        executor.add_node(n)
    deadline = time.monotonic() + 10
    while (peer.states.get_subscription_count() == 0
           or peer.setpoints.get_subscription_count() == 0
           or slave.pub_effort.get_subscription_count() == 0
           or not slave.senders.settled) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return peer


def joint_states(t_ns: int, position: float = 0.0) -> JointState:
    """Every joint of the table at ``position``, at rest, stamped ``t_ns``."""
    msg = JointState(name=list(ALL_JOINTS), position=[position] * len(ALL_JOINTS),
                     velocity=[0.0] * len(ALL_JOINTS))
    msg.header.stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
    return msg
