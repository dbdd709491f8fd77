"""The raw-CDR readers equal the full deserialization and the writers equal
``serialize_message`` (the hot-path messages)."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from lower_body_msgs_py.cdr import (
    Float64MultiArrayWriter,
    JointEntryReader,
    JointStateView,
    JointStateWriter,
    SetpointWriter,
    header_stamp_ns_from_cdr,
)
from lower_body_msgs_py.conversions import (
    MAX_SETPOINT_VALIDITY_NS,
    effort_command_from_entry,
    effort_command_from_msg,
    joint_state_msg,
    servo_state_from_msg,
    servo_state_msg,
    setpoint_from_fields,
    setpoint_from_msg,
    setpoint_msg,
    stamp_ns,
)
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import SERVO_STATE_FIELDS, ServoState, Setpoint
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory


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
        as_array = np.array(got)  # at once, not element by element: the same bits
        assert as_array.dtype == np.float64 and as_array.flags.writeable
        assert as_array.tobytes() == np.array(want, dtype=np.float64).tobytes()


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


def _bits(x):
    return None if x is None else struct.pack('<d', x)


def _entry_is(entry, msg, joint):
    """The reader's entry says what the deserialized message says about ``joint``."""
    names = list(msg.name)
    i = names.index(joint) if joint in names else None
    assert entry.stamp_ns == stamp_ns(msg.header.stamp)
    assert entry.names == names and entry.index == i
    assert entry.counts == (len(msg.position), len(msg.velocity), len(msg.effort))
    for field in ('position', 'velocity', 'effort'):
        seq = getattr(msg, field)
        want = seq[i] if i is not None and i < len(seq) else None
        assert _bits(getattr(entry, field)) == _bits(want), field


def test_joint_entry_reader_equals_deserialization_across_changing_layouts():
    """Layouts alternate (names, counts, frame id, the joint absent or beyond a sequence);
    within a layout only the stamp and the values change, as on the loop."""
    joint = 'right_knee_pitch'
    layouts = [(ALL_JOINTS, (10, 10, 10), ''), (ALL_JOINTS, (10, 10, 0), ''),
               ([joint], (0, 0, 1), ''), ([joint], (0, 0, 1), 'frame'),
               (['left_knee_pitch'], (0, 0, 1), ''), ([joint, 'x'], (2, 1, 0), 'b')]
    rng = np.random.default_rng(3)
    reader = JointEntryReader(joint)
    for k in range(60):
        names, counts, frame_id = layouts[(k // 3) % len(layouts)]
        values = [rng.normal(size=n) * 10.0 ** rng.integers(-300, 300) for n in counts]
        if counts[0]:
            values[0][0] = float('nan')
        msg = joint_state_msg(int(rng.integers(0, 2**40)), names, *[v.tolist() for v in values])
        msg.header.frame_id = frame_id
        raw = serialize_message(msg)
        _entry_is(reader.read(raw), deserialize_message(raw, JointState), joint)


def test_joint_entry_reader_does_not_reuse_a_layout_of_the_same_length():
    """Same byte length, other names: the joint moved or is gone, and the reader sees it."""
    joint = 'knee_a'
    reader = JointEntryReader(joint)
    for names in (['knee_a', 'knee_b'], ['knee_b', 'knee_a'], ['knee_c', 'knee_b'],
                  ['knee_a', 'knee_b']):
        msg = joint_state_msg(5, names, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
        raw = serialize_message(msg)
        _entry_is(reader.read(raw), msg, joint)


def test_joint_entry_reader_rejects_truncated_buffers_and_reads_on_after_them():
    joint = 'right_knee_pitch'
    reader = JointEntryReader(joint)
    msg = joint_state_msg(1, ALL_JOINTS, [0.5] * 10, [0.25] * 10, [0.125] * 10)
    raw = serialize_message(msg)
    _entry_is(reader.read(raw), msg, joint)
    for cut in (len(raw) - 1, len(raw) // 2, 20, 3):
        with pytest.raises(InvalidInputError):
            reader.read(raw[:cut])
    _entry_is(reader.read(raw), msg, joint)


@pytest.mark.parametrize('names,efforts', [
    (['right_knee_pitch'], [1.5]), (['right_knee_pitch'], [float('nan')]),
    (['right_knee_pitch'], []), (['right_knee_pitch'], [1.0, 2.0]),
    (['left_knee_pitch'], [1.0]), (['right_knee_pitch', 'x'], [1.0, 2.0]), ([], []),
])
def test_effort_command_from_the_entry_equals_the_one_from_the_message(names, efforts):
    joint = 'right_knee_pitch'
    msg = joint_state_msg(7_000_000, names, [], [], efforts)
    entry = JointEntryReader(joint).read(serialize_message(msg))
    try:
        want = effort_command_from_msg(msg, joint)
    except InvalidInputError as err:
        with pytest.raises(InvalidInputError) as got:
            effort_command_from_entry(entry, joint)
        assert str(got.value).split('(')[0] == str(err).split('(')[0]
    else:
        assert effort_command_from_entry(entry, joint) == want


# --- writers -------------------------------------------------------------------------------

def _same_bytes_but_padding(ours: bytes, theirs: bytes, padding) -> None:
    """rmw's buffer may run longer and leaves padding uninitialised: compare the rest."""
    assert len(theirs) >= len(ours)
    free = set(padding)
    diff = [i for i in range(len(ours)) if i not in free and ours[i] != theirs[i]]
    assert not diff, f'bytes differ at {diff[:10]}'


@pytest.mark.parametrize('names,counts,frame_id', [
    (ALL_JOINTS, (10, 10, 10), ''),
    (['right_knee_pitch'], (0, 0, 1), ''),     # an effort command
    (['a', 'bb', 'ccc'], (3, 0, 2), 'base'),
    ([], (0, 0, 0), 'x'),
])
def test_joint_state_writer_equals_serialize_message(names, counts, frame_id):
    writer = JointStateWriter(names, *counts)
    rng = np.random.default_rng(len(names))
    for t_ns in (0, 1_000_000, 123_456_789_012):
        values = [rng.normal(size=n) * 10.0 ** rng.integers(-300, 300) for n in counts]
        msg = joint_state_msg(t_ns, names, *[v.tolist() for v in values])
        msg.header.frame_id = frame_id
        if frame_id:
            writer = JointStateWriter(names, *counts, frame_id=frame_id)
        ours = writer.serialize(t_ns, *values)
        _same_bytes_but_padding(ours, serialize_message(msg), writer.padding)
        back = deserialize_message(ours, JointState)
        assert stamp_ns(back.header.stamp) == t_ns and list(back.name) == list(names)
        for field, v in zip(('position', 'velocity', 'effort'), values):
            assert np.array_equal(np.array(getattr(back, field)), v)


def test_joint_state_writer_rejects_wrong_lengths():
    writer = JointStateWriter(['a', 'b'], 2, 2, 2)
    with pytest.raises(ValueError):
        writer.serialize(0, [1.0], [1.0, 2.0], [1.0, 2.0])


def test_float64_multi_array_writer_equals_serialize_message():
    label = ','.join(SERVO_STATE_FIELDS)
    writer = Float64MultiArrayWriter(label, len(SERVO_STATE_FIELDS), len(SERVO_STATE_FIELDS))
    state = ServoState(5_000_000, 0.1, -0.2, 1e-3, 3.5, -1.25, 12.0, True, 2)
    ours = writer.serialize(state.as_tuple())
    _same_bytes_but_padding(ours, serialize_message(servo_state_msg(state)), writer.padding)
    assert servo_state_from_msg(deserialize_message(ours, Float64MultiArray)) == state
    with pytest.raises(ValueError):
        writer.serialize([1.0])


@pytest.mark.parametrize('sp', [Setpoint(0, 0.0), Setpoint(1_234_567_890, 0.1, -0.2, 3.0, 4.5),
                                Setpoint(2**31 * 10**9 - 1, -1e300, 5e-324, -0.0, 7.0,
                                         MAX_SETPOINT_VALIDITY_NS)])
def test_setpoint_writer_equals_serialize_message_and_reads_back(sp):
    joint = 'right_knee_pitch'
    writer = SetpointWriter(joint)
    ours = writer.serialize(sp)
    theirs = serialize_message(setpoint_msg(joint, sp))
    _same_bytes_but_padding(ours, theirs, writer.padding)
    assert setpoint_from_msg(deserialize_message(ours, JointTrajectory), joint) == sp
    for raw in (ours, theirs):  # rmw's padding bytes are not ours: read all the same
        assert setpoint_from_fields(*writer.fields(raw)) == sp


def test_a_set_point_valid_for_longer_than_the_limit_is_rejected_by_both_readers():
    joint = 'right_knee_pitch'
    writer = SetpointWriter(joint)
    raw = writer.serialize(Setpoint(0, 0.1, valid_for_ns=MAX_SETPOINT_VALIDITY_NS + 1))
    assert writer.fields(raw)[2] == MAX_SETPOINT_VALIDITY_NS + 1  # the bytes carry it
    with pytest.raises(InvalidInputError, match='validity'):
        setpoint_from_fields(*writer.fields(raw))
    with pytest.raises(InvalidInputError, match='validity'):
        setpoint_from_msg(deserialize_message(raw, JointTrajectory), joint)


def test_setpoint_fields_refuse_every_other_layout():
    """Another joint, two points, a missing or an extra value, a frame id: None, so the
    slave decodes those in full and applies the full checks."""
    joint = 'right_knee_pitch'
    writer = SetpointWriter(joint)
    base = setpoint_msg(joint, Setpoint(5, 0.1, 0.2, 0.3, 0.4))
    variants = []
    other = setpoint_msg('right_knee_pitcx', Setpoint(5, 0.1))  # same length, other name
    variants.append(other)
    two = setpoint_msg(joint, Setpoint(5, 0.1))
    two.points = [two.points[0], two.points[0]]
    variants.append(two)
    for field in ('velocities', 'accelerations', 'effort'):
        for values in ([], [1.0, 2.0]):
            m = setpoint_msg(joint, Setpoint(5, 0.1))
            setattr(m.points[0], field, values)
            variants.append(m)
    framed = setpoint_msg(joint, Setpoint(5, 0.1))
    framed.header.frame_id = 'base'
    variants.append(framed)
    assert writer.fields(serialize_message(base)) is not None
    for m in variants:
        assert writer.fields(serialize_message(m)) is None


@pytest.mark.parametrize('values,valid_for', [((float('nan'), 0.0, 0.0, 0.0), 5),
                                               ((0.0, float('inf'), 0.0, 0.0), 5),
                                               ((0.0, 0.0, 0.0, 0.0), 0)])
def test_setpoint_from_fields_rejects_what_setpoint_from_msg_rejects(values, valid_for):
    joint = 'right_knee_pitch'
    writer = SetpointWriter(joint)
    raw = writer.serialize(Setpoint(5, *values, valid_for))
    with pytest.raises(InvalidInputError):
        setpoint_from_msg(deserialize_message(raw, JointTrajectory), joint)
    with pytest.raises(InvalidInputError):
        setpoint_from_fields(*writer.fields(raw))
