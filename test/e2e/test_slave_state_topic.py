"""A slave publishes its servo state only while somebody reads it, and starts as soon as
a reader matches.

The state topic is for the recorder and tools. The slave does not ask rmw for the reader
count every tick (too costly); it keeps the count from the publisher's
matched event and refreshes it from its 50 ms watchdog. A reader that joins must get the
states of the steps after it matched, and a reader that leaves must stop the publishing.
"""
from __future__ import annotations

import time

import pytest
import rclpy
import rclpy.executors
from joint_slave.node import SlaveNode
from lower_body_msgs_py import topics
from lower_body_msgs_py.conversions import setpoint_msg
from lower_body_msgs_py.values import Setpoint
from lower_body_runtime import qos
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from ..support.slave_peer import joint_states, sim_and_master_of

pytestmark = pytest.mark.dds
JOINT = 'right_knee_pitch'
STEP_NS = 1_000_000


def test_state_goes_out_only_while_a_reader_listens():
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    slave = SlaveNode(context=context, parameter_overrides=[Parameter('joint', value=JOINT)])
    peer = sim_and_master_of(slave, executor)
    states, setpoints, answers = peer.states, peer.setpoints, peer.answers
    try:
        step = [0]

        def spin_until(done, seconds: float) -> bool:
            """Drive one step per 2 ms (each with a set-point valid for it) until done()."""
            end = time.monotonic() + seconds
            while time.monotonic() < end and not done():
                t = step[0] * STEP_NS
                setpoints.publish(setpoint_msg(JOINT, Setpoint(t, 0.0, 0.0, 0.0, 0.0,
                                                               t + 100 * STEP_NS)))
                states.publish(joint_states(t))
                step[0] += 1
                for _ in range(4):
                    executor.spin_once(timeout_sec=0.0005)
            return done()

        def drain(done, seconds: float) -> bool:
            """Spin without driving steps until done(): what is in flight arrives."""
            end = time.monotonic() + seconds
            while time.monotonic() < end and not done():
                executor.spin_once(timeout_sec=0.005)
            return done()

        def quiet(turns: int = 20):
            """True once no tick and no state came for ``turns`` executor turns in a row."""
            seen, calm = [None], [0]

            def done() -> bool:
                now = (slave.ticks, len(received))
                calm[0] = calm[0] + 1 if now == seen[0] else 0
                seen[0] = now
                return calm[0] >= turns
            return done

        assert spin_until(lambda: len(answers) > 20, 10.0), 'the slave never answered'
        assert slave.loop.state.state_readers == 0
        ticks_before = slave.ticks

        received: list[Float64MultiArray] = []
        reader = peer.node.create_subscription(Float64MultiArray, topics.state(JOINT),
                                          received.append, qos.CONTROL)
        assert spin_until(lambda: len(received) >= 20, 10.0), \
            f'only {len(received)} states after a reader joined'
        assert slave.loop.state.state_readers == 1
        # Once it matched, every tick's state went out: the count came with the match. (A
        # state still in flight here only moves matched_at later, i.e. makes the check
        # below laxer, never fail.)
        drain(quiet(), 5.0)
        matched_at = slave.ticks - len(received)
        assert matched_at >= ticks_before
        assert spin_until(lambda: False, 0.2) is False
        assert drain(lambda: slave.ticks - matched_at <= len(received), 5.0), \
            f'{slave.ticks - matched_at - len(received)} ticks sent no state'

        peer.node.destroy_subscription(reader)
        assert spin_until(lambda: slave.loop.state.state_readers == 0, 5.0), \
            'the slave still counts a reader that left'
    finally:
        executor.shutdown()
        slave.destroy_node()
        peer.node.destroy_node()
        context.try_shutdown()


def test_in_lockstep_the_diagnostics_carry_the_sensor_time_without_clock():
    """The slave does not read /clock (the launcher leaves use_sim_time off): its time is
    the stamp of the last /joint_states it servoed, what /clock would have said then."""
    from diagnostic_msgs.msg import DiagnosticArray

    context = rclpy.Context()
    rclpy.init(context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    slave = SlaveNode(context=context, parameter_overrides=[Parameter('joint', value=JOINT)])
    assert slave.lockstep and not slave.get_parameter('use_sim_time').value
    peer = sim_and_master_of(slave, executor)
    try:
        t = 1234 * STEP_NS
        end = time.monotonic() + 10
        while slave.ticks == 0 and time.monotonic() < end:
            peer.setpoints.publish(setpoint_msg(JOINT, Setpoint(t, 0.0, 0.0, 0.0, 0.0,
                                                                100 * STEP_NS)))
            peer.states.publish(joint_states(t))
            for _ in range(4):
                executor.spin_once(timeout_sec=0.0005)
        assert slave.ticks > 0, 'the slave never ticked'
        sent: list[DiagnosticArray] = []
        slave.pub_diag.publish = sent.append
        slave._publish_diagnostics()
        stamp = sent[0].header.stamp
        assert stamp.sec * 1_000_000_000 + stamp.nanosec == t  # 1.234 s, not the wall clock
    finally:
        executor.shutdown()
        slave.destroy_node()
        peer.node.destroy_node()
        context.try_shutdown()
