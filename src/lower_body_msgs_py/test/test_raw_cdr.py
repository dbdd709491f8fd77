"""The raw-CDR stamp reader equals the full deserialization (issue 6: hot-path parsing)."""
from __future__ import annotations

import pytest
from lower_body_msgs_py.conversions import (
    header_stamp_ns_from_cdr,
    joint_state_msg,
    setpoint_msg,
    stamp_ns,
)
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import Setpoint
from rclpy.serialization import serialize_message


@pytest.mark.parametrize('t_ns', [0, 1_000_000, 123_456_789_012, 2**31 * 10**9 - 1])
def test_stamp_of_serialized_joint_state_and_setpoint(t_ns):
    js = joint_state_msg(t_ns, ALL_JOINTS, [0.1] * 10, [0.2] * 10, [0.3] * 10)
    assert header_stamp_ns_from_cdr(serialize_message(js)) == stamp_ns(js.header.stamp) == t_ns
    sp = setpoint_msg('right_knee_pitch', Setpoint(t_ns, 0.5))
    assert header_stamp_ns_from_cdr(serialize_message(sp)) == t_ns


def test_short_buffer_is_rejected():
    with pytest.raises(InvalidInputError):
        header_stamp_ns_from_cdr(b'\x00\x01\x00\x00')
