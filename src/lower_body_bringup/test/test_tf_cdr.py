"""A TransformStamped's CDR as a TFMessage's (``lower_body_bringup.tf_cdr``): what the
recorder writes on /tf decodes, with mcap-ros2's reader of the recorded schema, to the same
transform, for frame names of every length modulo 8 (the padding before the float64s)."""
from __future__ import annotations

import pytest
from geometry_msgs.msg import TransformStamped
from lower_body_bringup.msgdefs import message_definition
from lower_body_bringup.tf_cdr import tf_message_cdr
from lower_body_msgs_py.errors import InvalidInputError
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message


@pytest.fixture(scope='module')
def decode():
    schema = Schema(id=1, name='tf2_msgs/msg/TFMessage', encoding='ros2msg',
                    data=message_definition('tf2_msgs/msg/TFMessage').encode())
    return DecoderFactory().decoder_for('cdr', schema)


@pytest.mark.parametrize('frame', ['w', 'wo', 'wor', 'worl', 'world', 'world_', 'world_f',
                                   'world_fr'])
@pytest.mark.parametrize('child', ['pelvis', 'right_hip_yaw_link'])
def test_the_tf_message_holds_the_transform(decode, frame, child):
    t = TransformStamped()
    t.header.stamp.sec, t.header.stamp.nanosec = 12, 345_000_000
    t.header.frame_id, t.child_frame_id = frame, child
    tr = t.transform
    tr.translation.x, tr.translation.y, tr.translation.z = 1.25, -0.5, 0.7097
    tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w = 0.1, -0.2, 0.3, 0.927
    (got,) = decode(tf_message_cdr(serialize_message(t))).transforms
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (12, 345_000_000)
    assert (got.header.frame_id, got.child_frame_id) == (frame, child)
    g = got.transform
    assert (g.translation.x, g.translation.y, g.translation.z) == (1.25, -0.5, 0.7097)
    assert (g.rotation.x, g.rotation.y, g.rotation.z, g.rotation.w) == (0.1, -0.2, 0.3, 0.927)


def test_a_cut_or_big_endian_message_is_refused():
    raw = serialize_message(TransformStamped())
    with pytest.raises(InvalidInputError):
        tf_message_cdr(raw[:-8])
    with pytest.raises(InvalidInputError):
        tf_message_cdr(b'\x00\x00' + raw[2:])
