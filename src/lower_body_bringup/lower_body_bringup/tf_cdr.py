"""One geometry_msgs/TransformStamped's CDR bytes as a tf2_msgs/TFMessage's, without tf2_msgs.

Without tf2_msgs (the PyPI wheels) the sim and the state publisher put their transforms on
``/lower_body/tf`` and ``/lower_body/tf_static`` as single ``TransformStamped`` messages
(docs/topics.md). Foxglove and RViz look for ``tf2_msgs/msg/TFMessage`` on ``/tf``; the
recorder therefore writes each of those transforms on ``/tf`` (``/tf_static``) too, as a
``TFMessage`` of one transform, re-encoded here. CDR aligns each primitive to its size from
the start of the payload (after the 4-byte encapsulation header): the sequence's 4-byte
length in front of the transform shifts every field, and the float64s' padding with them,
so the bytes are re-encoded field by field, not copied.
"""
from __future__ import annotations

import struct

from lower_body_msgs_py.errors import InvalidInputError

#: CDR, little-endian (what rmw_fastrtps writes on x86 and ARM).
_CDR_LE = b'\x00\x01'


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def _read_transform(payload: bytes) -> tuple[int, int, bytes, bytes, bytes]:
    """(sec, nanosec, frame_id, child_frame_id with their NULs, the 7 float64s' bytes) of a
    TransformStamped payload."""
    sec, nanosec, n = struct.unpack_from('<iII', payload, 0)
    o = 12
    frame = payload[o:o + n]
    o = _align(o + n, 4)
    (n,) = struct.unpack_from('<I', payload, o)
    child = payload[o + 4:o + 4 + n]
    o = _align(o + 4 + n, 8)
    values = payload[o:o + 56]
    if len(values) != 56 or not frame.endswith(b'\x00') or not child.endswith(b'\x00'):
        raise InvalidInputError(f'TransformStamped CDR cut short ({len(payload)} bytes)')
    return sec, nanosec, frame, child, values


def tf_message_cdr(transform_stamped: bytes) -> bytes:
    """The CDR of ``tf2_msgs/TFMessage(transforms=[t])`` for the CDR of the
    ``geometry_msgs/TransformStamped`` t."""
    if transform_stamped[:2] != _CDR_LE:
        raise InvalidInputError('TransformStamped CDR: encapsulation '
                                f'{transform_stamped[:2].hex()}, not little-endian (0001)')
    sec, nanosec, frame, child, values = _read_transform(transform_stamped[4:])
    out = bytearray(struct.pack('<IiII', 1, sec, nanosec, len(frame)))  # count, stamp, len
    out += frame
    out += bytes(_align(len(out), 4) - len(out))
    out += struct.pack('<I', len(child)) + child
    out += bytes(_align(len(out), 8) - len(out))
    out += values
    return transform_stamped[:4] + bytes(out)
