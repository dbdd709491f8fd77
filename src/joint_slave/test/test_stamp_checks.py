"""A slave judges the stamps it is sent: a reading or a set-point stamped where no sim step
can be is rejected and counted, never latched, and the loop goes on with the real ones.
Both paths: the compiled loop state and C tick, and pure Python."""
from __future__ import annotations

import pytest
from joint_slave.loop_state import MAX_SETPOINT_LEAD_NS, MAX_STAMP_JUMP_NS
from joint_slave.node import SlaveNode
from lower_body_msgs_py.cdr import SetpointWriter
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import Setpoint
from lower_body_runtime import acceleration
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.dds
JOINT = 'right_knee_pitch'
MS = 1_000_000
FAR = (2**31 - 1) * 1_000_000_000  # sec = 2^31 - 1: the largest stamp a header holds


@pytest.fixture(params=['compiled', 'python'])
def slave(request, context, monkeypatch):
    monkeypatch.setenv(acceleration.ENV, request.param)
    node = SlaveNode(context=context, parameter_overrides=[
        Parameter('joint', value=JOINT), Parameter('clock_mode', value='realtime')])
    yield node
    node.destroy_node()


def _states(t_ns: int, q: float = 0.1) -> bytes:
    n = len(ALL_JOINTS)
    position = [0.0] * n
    position[ALL_JOINTS.index(JOINT)] = q
    msg = JointState(name=list(ALL_JOINTS), position=position, velocity=[0.0] * n,
                     effort=[0.0] * n)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return serialize_message(msg)


def _run(slave: SlaveNode, first: int, last: int, every: int = 5) -> None:
    """The sim's steps [first, last] ms and the master's set-point each ``every`` ms."""
    writer = SetpointWriter(JOINT)
    for k in range(first, last + 1):
        if k % every == 0:
            slave.loop.on_setpoint_raw(writer.serialize(Setpoint(k * MS, 0.1, 0.0, 0.0, 0.0,
                                                             every * MS)))
        slave._tick_callback(_states(k * MS))


def test_a_reading_stamped_beyond_any_sim_step_is_rejected_and_the_loop_goes_on(slave):
    _run(slave, 0, 20)
    assert slave.loop.state.last_stamp == 20 * MS
    for stamp in (FAR, 20 * MS + MAX_STAMP_JUMP_NS + 1):
        rejected = slave.loop.rejected
        slave._tick_callback(_states(stamp))
        assert slave.loop.rejected == rejected + 1 and slave.loop.state.last_stamp == 20 * MS
    _run(slave, 21, 40)  # the real steps are ticked, not ignored as older
    assert slave.loop.state.last_stamp == 40 * MS and slave.ticks == 41


def test_a_step_within_the_jump_limit_is_a_step(slave):
    _run(slave, 0, 5)
    slave._tick_callback(_states(5 * MS + MAX_STAMP_JUMP_NS))  # at the limit: accepted
    assert slave.loop.state.last_stamp == 5 * MS + MAX_STAMP_JUMP_NS


def test_set_points_stamped_too_far_ahead_cannot_evict_the_ones_in_use(slave):
    _run(slave, 0, 10)
    writer, rejected = SetpointWriter(JOINT), slave.loop.rejected
    for k in range(20):  # more than the buffer keeps
        slave.loop.on_setpoint_raw(writer.serialize(Setpoint(FAR - k, 9.0)))
        slave.loop.on_setpoint_raw(writer.serialize(
            Setpoint(10 * MS + MAX_SETPOINT_LEAD_NS + 1 + k, 9.0)))
    assert slave.loop.rejected == rejected + 40
    assert [sp.stamp_ns for sp in slave.loop.state.setpoints.items] == [0, 5 * MS, 10 * MS]
    _run(slave, 11, 12)
    assert slave.loop.last_output.state.error_rad != pytest.approx(9.0, abs=1.0)


def test_set_points_filed_before_the_first_reading_are_judged_by_it(slave):
    writer = SetpointWriter(JOINT)
    slave.loop.on_setpoint_raw(writer.serialize(Setpoint(0, 0.1, valid_for_ns=5 * MS)))
    slave.loop.on_setpoint_raw(writer.serialize(Setpoint(FAR, 9.0)))  # nothing to judge by yet
    assert len(slave.loop.state.setpoints) == 2
    slave._tick_callback(_states(0))
    assert [sp.stamp_ns for sp in slave.loop.state.setpoints.items] == [0]


def test_a_set_point_valid_for_longer_than_the_limit_is_rejected(slave):
    writer, rejected = SetpointWriter(JOINT), slave.loop.rejected
    slave.loop.on_setpoint_raw(writer.serialize(Setpoint(0, 0.1, valid_for_ns=68 * 365 * 86400
                                                     * 10**9 // 100)))
    assert slave.loop.rejected == rejected + 1 and not slave.loop.state.setpoints


def test_after_losing_its_sensor_a_slave_takes_the_next_reading_whatever_its_stamp(slave):
    """A sim restarted from step 0, or a bogus stamp held: the watchdog latched the brake;
    the next reading is taken (and the brake stays latched)."""
    _run(slave, 1000, 1010)
    slave.loop.state.sensor_lost = True  # as the watchdog sets it, with the brake
    slave.servo.brake('sensor data lost')
    slave._tick_callback(_states(3 * MS))
    assert slave.loop.state.last_stamp == 3 * MS and not slave.sensor_lost
    assert slave.servo.latched
