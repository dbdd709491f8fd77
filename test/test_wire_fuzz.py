"""Fuzzing every hand-written wire parser of the loop, Python and compiled, against rmw's.

The loop reads its serialized messages without rclpy's converters
(``lower_body_msgs_py.cdr``: the full ``JointStateView``, the layout-keeping
``JointEntryReader``, ``SetpointWriter.fields``, ``header_stamp_ns_from_cdr``) and, where
compiled, in place at a layout those readers learned (the sim's ``CommandLayout``, the
slave's C tick). Each gets 10^5 messages made from a valid one: truncated, extended with
random bytes, one to three bits flipped, one byte overwritten, or random bytes altogether
(and, for the readers that keep a layout, its values and stamp redrawn, which a valid
message of the same layout does). The reference is ``rclpy.serialization
.deserialize_message`` (Fast CDR, as rmw takes them).

Asserted of every message:

* **no crash**: a parser raises nothing but ``InvalidInputError``;
* **nothing malformed accepted**: what the reference rejects, every parser rejects (the
  compiled ones hand it to Python);
* **what is accepted is the message**: every field read equals the reference's, floats to
  the bit;
* our readers may reject what the reference accepts only for the stated reasons (a string
  without its NUL or with one inside, a name that is not UTF-8, an encapsulation other
  than plain CDR), which are counted and printed.

The random streams are seeded: every run sees the same messages.
"""
from __future__ import annotations

import math
import struct
from collections import Counter

import numpy as np
import pytest
from lower_body_msgs_py.cdr import (
    JointEntryReader,
    JointStateView,
    JointStateWriter,
    SetpointWriter,
    header_stamp_ns_from_cdr,
)
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import Setpoint
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

CASES = 100_000
JOINT = 'right_knee_pitch'
KINDS = ('truncated', 'extended', 'bits flipped', 'byte overwritten', 'random', 'redrawn')
#: Why our readers may refuse what rmw takes (each a malformed message for the loop).
STRICTER = ('terminating NUL', 'NUL inside', "'utf-8' codec", 'encapsulation')


def mutate(raw: bytes, rng: np.random.Generator, redraw) -> tuple[str, bytes]:
    """One mutation of ``raw`` and its kind; ``redraw()`` gives a valid message of the same
    layout with new values and stamp."""
    kind = KINDS[rng.integers(len(KINDS))]
    if kind == 'truncated':
        return kind, raw[:rng.integers(len(raw))]
    if kind == 'extended':
        return kind, raw + rng.bytes(int(rng.integers(1, 64)))
    if kind == 'bits flipped':
        b = bytearray(raw)
        for i in rng.integers(0, 8 * len(b), rng.integers(1, 4)):
            b[i // 8] ^= 1 << (i % 8)
        return kind, bytes(b)
    if kind == 'byte overwritten':
        b = bytearray(raw)
        b[rng.integers(len(b))] = rng.integers(256)
        return kind, bytes(b)
    if kind == 'random':
        return kind, rng.bytes(int(rng.integers(0, 2 * len(raw))))
    return kind, redraw()


class Values:
    """Random float64s drawn in bulk (a draw per message would cost more than the parsers),
    the odd NaN, infinity and subnormal among them."""

    def __init__(self, rng: np.random.Generator, size: int = 1 << 16):
        values = rng.normal(0.0, 2.0, size)
        odd = rng.random(size) < 0.05
        values[odd] = rng.choice([math.nan, math.inf, -math.inf, 5e-324, 0.0], odd.sum())
        self._values, self._at = values.tolist(), 0

    def take(self, n: int) -> list[float]:
        if self._at + n > len(self._values):
            self._at = 0
        self._at += n
        return self._values[self._at - n:self._at]


def _same_bits(a, b) -> bool:
    return np.asarray(a, np.float64).tobytes() == np.asarray(b, np.float64).tobytes()


def _reference(raw: bytes, msg_type):
    try:
        return deserialize_message(raw, msg_type)
    except Exception:  # noqa: BLE001 - rmw's errors of a malformed buffer, whatever they are
        return None


def _stricter(err: InvalidInputError) -> str:
    reason = next((r for r in STRICTER if r in str(err)), None)
    assert reason is not None, f'rejected what rmw accepts, for no stated reason: {err}'
    return reason


class Tally:
    """What happened to the cases, printed for the closing note."""

    def __init__(self, name: str):
        self.name, self.kinds, self.outcomes = name, Counter(), Counter()

    def __call__(self, kind: str, outcome: str) -> None:
        self.kinds[kind] += 1
        self.outcomes[outcome] += 1

    def check(self) -> None:
        print(f'\n{self.name}: {sum(self.kinds.values())} cases {dict(self.kinds)}; '
              f'{dict(self.outcomes)}')
        assert sum(self.kinds.values()) >= CASES
        assert all(self.kinds[k] > CASES // 10 for k in KINDS), self.kinds


#: Written as the sim writes them (``JointStateWriter`` is byte-identical to rmw's
#: ``serialize_message``: ``test_raw_cdr.py``), at a fraction of its cost.
_STATES = JointStateWriter(ALL_JOINTS, *(len(ALL_JOINTS),) * 3)


def _joint_states(values: Values, t_ns: int) -> bytes:
    n = len(ALL_JOINTS)
    return _STATES.serialize(t_ns, values.take(n), values.take(n), values.take(n))


def _any_stamp(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 * 10**9))


def test_the_joint_state_view_accepts_nothing_malformed_and_reads_what_rmw_reads():
    rng, tally = np.random.default_rng(1), Tally('JointStateView')
    values = Values(rng)
    for k in range(CASES):
        kind, raw = mutate(_joint_states(values, k * 1_000_000), rng,
                           lambda: _joint_states(values, _any_stamp(rng)))
        ref = _reference(raw, JointState)
        try:
            view = JointStateView(raw, {})
        except InvalidInputError as err:
            tally(kind, 'rejected' if ref is None else f'stricter: {_stricter(err)}')
            continue
        assert ref is not None, f'{kind}: accepted what rmw rejects: {raw.hex()}'
        assert (view.header.stamp.sec, view.header.stamp.nanosec) == (
            ref.header.stamp.sec, ref.header.stamp.nanosec)
        assert view.name == list(ref.name)
        for field in ('position', 'velocity', 'effort'):
            assert _same_bits(getattr(view, field), getattr(ref, field)), (kind, field)
        stamp = header_stamp_ns_from_cdr(raw)
        assert stamp == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
        tally(kind, 'read')
    tally.check()


def test_the_joint_entry_reader_keeps_no_layout_a_malformed_message_breaks():
    """One reader over the stream, as a slave's: a message of its layout is read in place,
    any other parsed in full; a mutated one must never be read at the old offsets."""
    rng, tally = np.random.default_rng(2), Tally('JointEntryReader')
    reader, values = JointEntryReader(JOINT), Values(rng)
    valid = _joint_states(values, 0)
    for k in range(CASES):
        if rng.random() < 0.3:
            valid = _joint_states(values, k * 1_000_000)  # the reader relearns the layout
        kind, raw = mutate(valid, rng, lambda: _joint_states(values, _any_stamp(rng)))
        ref = _reference(raw, JointState)
        learned = reader.learned
        try:
            entry = reader.read(raw)
        except InvalidInputError as err:
            tally(kind, 'rejected' if ref is None else f'stricter: {_stricter(err)}')
            reader.read(valid)  # and it reads on after it
            continue
        assert ref is not None, f'{kind}: accepted what rmw rejects: {raw.hex()}'
        names = list(ref.name)
        assert entry.names == names
        assert entry.stamp_ns == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
        assert entry.counts == (len(ref.position), len(ref.velocity), len(ref.effort))
        i = names.index(JOINT) if JOINT in names else None
        assert entry.index == i
        for got, seq in ((entry.position, ref.position), (entry.velocity, ref.velocity),
                         (entry.effort, ref.effort)):
            if i is None or i >= len(seq):
                assert got is None
            else:
                assert _same_bits(got, seq[i]), kind
        tally(kind, 'read in place' if reader.learned == learned else 'read in full')
    tally.check()
    assert tally.outcomes['read in place'] > CASES // 10


_SETPOINTS = SetpointWriter(JOINT)


def _setpoint(values: Values, rng: np.random.Generator, t_ns: int) -> bytes:
    position, velocity, acceleration, feedforward = values.take(4)
    return _SETPOINTS.serialize(Setpoint(t_ns, position, velocity, acceleration, feedforward,
                                         int(rng.integers(0, 2**31 * 10**9))))


def test_the_set_point_reader_reads_only_its_layout_and_what_rmw_reads():
    rng, tally = np.random.default_rng(3), Tally('SetpointWriter.fields')
    values = Values(rng)
    for k in range(CASES):
        kind, raw = mutate(_setpoint(values, rng, k * 5_000_000), rng,
                           lambda: _setpoint(values, rng, _any_stamp(rng)))
        fields = _SETPOINTS.fields(raw)
        if fields is None:  # not the layout: decoded in full by rclpy
            tally(kind, 'not its layout')
            continue
        ref = _reference(raw, JointTrajectory)
        assert ref is not None, f'{kind}: read what rmw rejects: {raw.hex()}'
        assert list(ref.joint_names) == [JOINT] and len(ref.points) == 1
        point = ref.points[0]
        stamp, read, valid_for = fields
        assert stamp == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
        assert valid_for == (point.time_from_start.sec * 10**9
                             + point.time_from_start.nanosec)
        for got, seq in zip(read, (point.positions, point.velocities, point.accelerations,
                                     point.effort)):
            assert len(seq) == 1 and _same_bits(got, seq[0]), kind
        tally(kind, 'read')
    tally.check()
    assert tally.outcomes['read'] > CASES // 10


_COMMANDS = JointStateWriter([JOINT], 0, 0, 1)  # a slave's effort command


def _effort_command(values: Values, t_ns: int) -> bytes:
    return _COMMANDS.serialize(t_ns, effort=values.take(1))


@pytest.mark.parametrize('path', ['compiled', 'python'])
def test_the_sims_command_layout_takes_in_place_only_a_command_of_its_layout(path, monkeypatch):
    """The C effort gate's layout check (and its Python twin): what it finds of the layout
    is a command for this joint that rmw reads, its effort at the offset found."""
    from lower_body_runtime import acceleration
    from lower_body_sim import command_layout, loop_state

    if path == 'compiled':
        if loop_state._simloop is None:
            pytest.skip('the sim\'s compiled loop state is not built (no C compiler)')
    else:
        monkeypatch.setenv(acceleration.ENV, 'python')
    layout = command_layout.make_command_layout()
    assert (type(layout) is command_layout.CommandLayout) == (path == 'python')
    reader = JointEntryReader(JOINT)
    rng, tally = np.random.default_rng(4), Tally(f'CommandLayout ({path})')
    f64, values = struct.Struct('<d'), Values(rng)
    for k in range(CASES):
        valid = _effort_command(values, k * 1_000_000)
        reader.read(valid)  # as the sim's Python path reads a command, then tells the layout
        command_layout.follow(layout, reader, JOINT)
        kind, raw = mutate(valid, rng, lambda: _effort_command(values, _any_stamp(rng)))
        at = layout.effort_at(raw)
        if at < 0:
            tally(kind, 'to Python')
            continue
        ref = _reference(raw, JointState)
        assert ref is not None, f'{kind}: took what rmw rejects: {raw.hex()}'
        assert list(ref.name) == [JOINT] and len(ref.effort) == 1
        assert not ref.position and not ref.velocity
        assert _same_bits(f64.unpack_from(raw, at)[0], ref.effort[0]), kind
        tally(kind, 'in place')
    tally.check()
    assert tally.outcomes['in place'] > CASES // 10


@pytest.mark.dds
def test_the_slaves_c_tick_ticks_in_place_only_a_reading_of_its_layout(context):
    """The slave's C tick on /joint_states: every message it ticks itself is one rmw reads,
    with the joint's position and velocity the reading it ticked. What it hands over goes
    to the Python tick if it parses (which learns its layout); a malformed one, which the
    Python tick would only count, is not run through it (the Python parser's fuzzing is
    above)."""
    from joint_slave import fast_tick
    from joint_slave.node import SlaveNode
    from rclpy.parameter import Parameter

    if fast_tick._fasttick is None:
        pytest.skip('the C tick is not built (no C compiler)')
    node = SlaveNode(context=context, parameter_overrides=[
        Parameter('joint', value=JOINT), Parameter('clock_mode', value='lockstep')])
    try:
        n, i = len(ALL_JOINTS), ALL_JOINTS.index(JOINT)
        loop = node.loop
        python_tick = loop.on_joint_states_raw

        def handed_over(raw: bytes) -> None:
            try:
                JointStateView(raw, {})
            except InvalidInputError:
                return  # malformed: the Python tick would count it and change nothing
            python_tick(raw)

        loop.on_joint_states_raw = handed_over
        tick = fast_tick.make_fast_tick(loop, node.pub_effort, node.pub_state)
        assert fast_tick.receive_thread_available(tick)
        limits = node.servo.config.limits
        rng, tally = np.random.default_rng(5), Tally('slave C tick')
        # The master's set-point every 5 ms, and readings about it: the C tick's own case
        # (tracking); the mutations make every other.
        middle = 0.5 * (limits.lower_rad + limits.upper_rad)
        noise = Values(rng)

        def reading(t_ns: int) -> bytes:
            q = [middle + 0.005 * x for x in noise.take(n)]
            v = [0.05 * x for x in noise.take(n)]
            return _STATES.serialize(t_ns, q, v, [0.0] * n)

        t = 0
        for k in range(CASES):
            t += 1_000_000
            if k % 5 == 0:
                loop.on_valid_setpoint(Setpoint(t, middle, valid_for_ns=5_000_000))
            kind, raw = mutate(reading(t), rng, lambda t=t: reading(t))
            before = tick.fallbacks
            tick(raw)
            if tick.fallbacks != before:
                tally(kind, 'to Python')
                continue
            ref = _reference(raw, JointState)
            assert ref is not None, f'{kind}: ticked what rmw rejects: {raw.hex()}'
            assert list(ref.name) == list(ALL_JOINTS)
            got = tick.reading()
            assert _same_bits([got.position_rad, got.velocity_rad_s],
                              [ref.position[i], ref.velocity[i]]), kind
            tally(kind, 'in place')
        tally.check()
        assert tally.outcomes['in place'] > CASES // 10
    finally:
        node.destroy_node()
