"""A slave ticking in the executor's thread: its set-points do not wake it, except while a
lockstep tick waits for one.

The master sends set-points periods ahead, so a slave files them when the next
/joint_states wakes it (``runtime.set_lazy``). A lockstep tick whose set-point is due
waits for it: then its arrival must wake the slave at once, not at the next cold poll or
the sim's re-send. (With the tick in the receive thread, the default, both readers are
taken there and neither wakes the executor: test_receive_thread_tick.py.)
"""
from __future__ import annotations

import time

import pytest
import rclpy
from joint_slave import node as slave_node
from joint_slave.node import SlaveNode
from lower_body_msgs_py.conversions import setpoint_msg
from lower_body_msgs_py.values import Setpoint
from lower_body_runtime import executor as runtime
from rclpy.parameter import Parameter

from ..support.slave_peer import PEER_WRITERS, joint_states, sim_and_master_of

pytestmark = pytest.mark.dds
JOINT = 'right_hip_pitch'
STEP_NS = 1_000_000


def test_a_waiting_lockstep_tick_is_woken_by_its_set_point_and_later_ones_are_filed(
        monkeypatch):
    # the C tick in the executor's thread (as where the receive thread is not available)
    monkeypatch.setattr(slave_node, 'receive_thread_available', lambda _tick: False)
    context = rclpy.Context()
    rclpy.init(context=context)
    slave = SlaveNode(context=context, parameter_overrides=[
        Parameter('joint', value=JOINT), Parameter('lockstep_wait_timeout_s', value=10.0),
        *PEER_WRITERS])
    executor = runtime.LeanExecutor(context=context)
    executor.cold_period_s = 2.0  # no cold poll serves anything within this test's bounds
    peer = sim_and_master_of(slave, executor)
    states, setpoints, answers = peer.states, peer.setpoints, peer.answers
    try:
        def spin_until(done, seconds):
            stop = time.monotonic() + seconds
            while not done() and time.monotonic() < stop:
                executor.spin_once(timeout_sec=0.005)
            return done()

        # Step 0 arrives before any set-point: the tick waits, and the reader is eager.
        states.publish(joint_states(0))
        assert spin_until(lambda: slave.loop.reading is not None, 5.0)
        assert not answers and slave.loop.state.woken_by_setpoints
        assert setpoints.get_subscription_count() == 1
        t0 = time.monotonic()
        setpoints.publish(setpoint_msg(JOINT, Setpoint(0, 0.0, 0.0, 0.0, 0.0, 50 * STEP_NS)))
        assert spin_until(lambda: answers, 5.0), 'the set-point did not wake the waiting tick'
        assert time.monotonic() - t0 < 1.5
        # Ticking: set-points no longer wake the slave, the next step's states file them.
        assert not slave.loop.state.woken_by_setpoints
        assert slave._setpoint_sub.handle.pointer not in executor._hot_wait_ptrs
        setpoints.publish(setpoint_msg(JOINT, Setpoint(STEP_NS, 0.1, 0.0, 0.0, 0.0,
                                                       50 * STEP_NS)))
        states.publish(joint_states(STEP_NS))
        assert spin_until(lambda: len(answers) == 2, 1.0)
        assert [sp.stamp_ns for sp in slave.loop.state.setpoints.items] == [0, STEP_NS]
    finally:
        executor.shutdown()
        slave.destroy_node()
        peer.node.destroy_node()
        context.try_shutdown()
