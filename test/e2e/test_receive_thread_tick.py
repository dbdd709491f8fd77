"""A slave's C tick in Fast DDS's receive thread (``fast_tick.ReceiveThreadTick``).

Under ``LeanExecutor`` the slave's /joint_states reader is ticked in the thread that
receives its messages, not in the executor's: the executor neither waits on it nor takes
from it, and pauses the receive thread whenever Python runs a callback of the node. The
set-points are filed there too. Here a peer publishes /joint_states at ~1 kHz and
set-points now and then while the executor spins in its own thread; every answer must be
the one the Python tick computes for that message, most of them ticked and most
set-points filed in the receive thread, and the node's watchdogs (Python timers reading
the state the receive thread leaves) must see a healthy joint.
"""
from __future__ import annotations

import threading
import time

import pytest
import rclpy
import rclpy.executors
from joint_slave import fast_tick
from joint_slave.node import SlaveNode
from lower_body_msgs_py import topics
from lower_body_msgs_py.conversions import setpoint_msg
from lower_body_msgs_py.values import Setpoint
from lower_body_runtime import executor as runtime
from lower_body_runtime import qos
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..support.slave_peer import joint_states

pytestmark = [pytest.mark.dds,
              pytest.mark.skipif(fast_tick._fasttick is None, reason='C tick not built')]
JOINT = 'right_knee_pitch'
STEP_NS = 1_000_000


def _slave(context, name: str, clock_mode: str) -> SlaveNode:
    return SlaveNode(name, context=context, parameter_overrides=[
        Parameter('joint', value=JOINT), Parameter('clock_mode', value=clock_mode),
        Parameter('lockstep_wait_timeout_s', value=5.0),
        Parameter('liveliness_lease_s', value=1.0),
        # fed by the test's node 'peer', standing in for the sim and the master
        Parameter('sim_node_name', value='peer'), Parameter('master_node_name', value='peer')])


@pytest.mark.parametrize('clock_mode', ['realtime', 'lockstep'])
def test_the_receive_thread_answers_every_step_as_the_python_tick_would(clock_mode):
    context = rclpy.Context()
    rclpy.init(context=context)
    slave = _slave(context, 'receive_thread', clock_mode)
    reference = _slave(context, 'reference', clock_mode)  # not spun: fed by hand
    reference._tick_callback = reference.loop.on_joint_states_raw
    reference.loop.publish_effort = lambda raw: None  # its answers are not the peer's to hear
    tick = slave.receive_thread_ticks[0].tick
    peer = rclpy.create_node('peer', context=context)
    states = peer.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL)
    setpoints = peer.create_publisher(JointTrajectory, topics.setpoint(JOINT),
                                      qos.supervised(slave.settings.lease_s))
    answers: list[bytes] = []
    peer.create_subscription(JointState, topics.effort_command(JOINT), answers.append,
                             qos.CONTROL, raw=True)
    executor = runtime.LeanExecutor(context=context)
    executor.add_node(slave)
    peer_executor = rclpy.executors.SingleThreadedExecutor(context=context)
    peer_executor.add_node(peer)
    stop = threading.Event()

    def spin(e):
        while not stop.is_set():
            e.spin_once(timeout_sec=0.01)

    threads = [threading.Thread(target=spin, args=(e,), daemon=True)
               for e in (executor, peer_executor)]
    for th in threads:
        th.start()
    try:
        end = time.monotonic() + 10
        while (states.get_subscription_count() == 0 or setpoints.get_subscription_count() == 0
               or slave.pub_effort.get_subscription_count() == 0
               or not slave.senders.settled) and time.monotonic() < end:
            time.sleep(0.01)
        assert tick.attached, 'the executor did not attach the receive-thread tick'
        n = 1500
        expected: list[bytes] = []
        for k in range(n):
            if k % 20 == 0:  # the master's next set-point, for 20 steps
                sp = Setpoint(k * STEP_NS, 0.2 + 0.001 * k, 0.5, 0.0, 0.0, 20 * STEP_NS)
                taken = sum(tick.rx_setpoint_counts[:3])
                setpoints.publish(setpoint_msg(JOINT, sp))
                reference.loop.on_valid_setpoint(sp)
                end = time.monotonic() + 2  # taken before the step (real time does not wait):
                while sum(tick.rx_setpoint_counts[:3]) == taken and time.monotonic() < end:
                    time.sleep(0.0002)  # filed, or kept for Python (the step then is too)
            raw = serialize_message(joint_states(k * STEP_NS, 0.2 * (k % 50) / 50))
            reference.loop.on_joint_states_raw(raw)
            expected.append(reference.loop.state.last_command)
            states.publish(raw)
            end = time.monotonic() + 2
            while len(answers) < len(expected) and time.monotonic() < end:
                time.sleep(0.0002)  # lockstep-like: the next step once this one is answered
        assert answers == expected, 'an answer differs from the Python tick\'s'
        rx_ticks, _resent, _older, handed, errors = tick.rx_counts
        assert rx_ticks > 0.5 * n, tick.rx_counts
        assert errors == 0
        filed, duplicates, for_python, dropped = tick.rx_setpoint_counts
        assert filed > 0.5 * n / 20 and duplicates == dropped == 0, tick.rx_setpoint_counts
        assert not slave.sensor_lost and not slave.servo.latched
    finally:
        stop.set()
        for th in threads:
            th.join(timeout=5)
        executor.shutdown()
        peer_executor.shutdown()
        assert not tick.attached, 'the executor\'s shutdown left the tick attached'
        for node in (slave, reference, peer):
            node.destroy_node()
        context.try_shutdown()
    # The watchdogs ran on the state the receive thread left: ticks were counted there.
    assert slave.ticks == n
