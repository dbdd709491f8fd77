"""A slave in lockstep treats the sim's re-sent step as sensor data.

The sim re-sends a step that some slave has not answered yet (packet loss, a slow peer).
A slave that has already answered it answers again, identically, and must not conclude
from the stamp not advancing that the actuator side is gone (under heavy loss it would latch
'sensor data lost' while another slave waits for its set-point). Silence, on the other hand,
is sensor loss.
"""
from __future__ import annotations

import time

import pytest
import rclpy
import rclpy.executors
from joint_slave.node import SlaveNode
from lower_body_msgs_py.conversions import setpoint_msg
from lower_body_msgs_py.values import Setpoint
from rclpy.parameter import Parameter

from ..support.slave_peer import PEER_WRITERS, joint_states, sim_and_master_of

pytestmark = pytest.mark.dds
JOINT = 'right_knee_pitch'
TIMEOUT_S = 1.0


@pytest.fixture
def graph():
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    slave = SlaveNode(context=context, parameter_overrides=[
        Parameter('joint', value=JOINT), Parameter('lockstep_wait_timeout_s', value=TIMEOUT_S),
        *PEER_WRITERS])
    peer = sim_and_master_of(slave, executor)
    states, setpoints, answers = peer.states, peer.setpoints, peer.answers

    def spin(seconds: float, resend_every_s: float | None, until=lambda: False) -> None:
        end = time.monotonic() + seconds
        next_send = time.monotonic()
        while time.monotonic() < end and not until():
            if resend_every_s is not None and time.monotonic() >= next_send:
                states.publish(joint_states(0))
                next_send += resend_every_s
            executor.spin_once(timeout_sec=0.01)

    # Step 0 with its set-point: the slave answers once.
    setpoints.publish(setpoint_msg(JOINT, Setpoint(0, 0.0, 0.0, 0.0, 0.0, 5_000_000)))
    spin(5.0, resend_every_s=0.1, until=lambda: answers)
    assert answers, 'the slave never answered step 0'
    yield slave, spin, answers
    executor.shutdown()
    slave.destroy_node()  # not left to the garbage collector: it would stay on the graph
    peer.node.destroy_node()
    context.try_shutdown()


def test_re_sent_steps_keep_the_sensor_alive(graph):
    slave, spin, answers = graph
    before = len(answers)
    spin(3 * TIMEOUT_S, resend_every_s=0.1)  # the sim stuck on step 0, asking again
    assert not slave.sensor_lost and not slave.servo.latched
    assert len(answers) > before  # and each re-send is answered again


def test_silence_is_sensor_loss(graph):
    slave, spin, _answers = graph
    spin(3 * TIMEOUT_S, resend_every_s=None, until=lambda: slave.sensor_lost)
    assert slave.sensor_lost and slave.servo.latched
