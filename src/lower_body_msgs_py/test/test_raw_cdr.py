"""The raw-CDR stamp reader equals the full deserialization (issue 6: hot-path parsing)."""
from __future__ import annotations

import struct

import pytest
from lower_body_msgs_py.conversions import (
    JointStateView,
    header_stamp_ns_from_cdr,
    joint_state_msg,
    setpoint_msg,
    stamp_ns,
)
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import Setpoint
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState


@pytest.mark.parametrize('t_ns', [0, 1_000_000, 123_456_789_012, 2**31 * 10**9 - 1])
def test_stamp_of_serialized_joint_state_and_setpoint(t_ns):
    js = joint_state_msg(t_ns, ALL_JOINTS, [0.1] * 10, [0.2] * 10, [0.3] * 10)
    assert header_stamp_ns_from_cdr(serialize_message(js)) == stamp_ns(js.header.stamp) == t_ns
    sp = setpoint_msg('right_knee_pitch', Setpoint(t_ns, 0.5))
    assert header_stamp_ns_from_cdr(serialize_message(sp)) == t_ns


def test_short_buffer_is_rejected():
    with pytest.raises(InvalidInputError):
        header_stamp_ns_from_cdr(b'\x00\x01\x00\x00')


def _same(view, msg):
    assert view.header.stamp.sec == msg.header.stamp.sec
    assert view.header.stamp.nanosec == msg.header.stamp.nanosec
    assert view.name == list(msg.name)
    for field in ('position', 'velocity', 'effort'):
        got, want = getattr(view, field), list(getattr(msg, field))
        assert len(got) == len(want)
        assert [struct.pack('<d', x) for x in got] == [struct.pack('<d', x) for x in want]


@pytest.mark.parametrize('frame_id', ['', 'a', 'base_link'])
@pytest.mark.parametrize('n_effort', [0, 3, 10])
def test_joint_state_view_equals_deserialization(frame_id, n_effort):
    cache: dict = {}
    for k, t_ns in enumerate((0, 1_000_000, 5_123_456_789)):
        msg = joint_state_msg(t_ns, ALL_JOINTS, [0.1 * k + 1e-17] * 10, [-2.5e300] * 10,
                              [float('nan')] * 10)
        msg.header.frame_id = frame_id
        msg.effort = [float(i) / 3 for i in range(n_effort)]
        msg.position[3] = float('-inf')
        raw = serialize_message(msg)
        _same(JointStateView(raw, cache), deserialize_message(raw, JointState))
    other = joint_state_msg(7, ['x', 'yy'], [1.0, 2.0], [3.0, 4.0], [])
    raw = serialize_message(other)  # new names: the cache must not be reused
    _same(JointStateView(raw, cache), deserialize_message(raw, JointState))


def test_joint_state_view_rejects_truncated_buffers():
    raw = serialize_message(joint_state_msg(1, ALL_JOINTS, [0.0] * 10, [0.0] * 10, [0.0] * 10))
    for cut in (len(raw) - 1, len(raw) // 2, 20):
        with pytest.raises(InvalidInputError):
            v = JointStateView(raw[:cut], {})
            v.velocity[9]
