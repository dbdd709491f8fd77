"""Serialized (CDR) messages on the hot paths, read and written without rclpy's converters.

rclpy turns every message into a Python object field by field (``convert_to_py`` /
``convert_from_py``); on the 1 kHz lockstep loop that costs more than the control law. The
few message shapes the loop carries are read and written here directly in their OMG CDR
(XCDR1) form, as ``rmw_serialize`` lays them out:

* bytes 0-3: the encapsulation header (``00 01 00 00``: plain CDR, little endian);
* then the fields in declaration order, every primitive aligned to its own size counted from
  byte 4; a ``string`` is ``uint32 length`` (NUL included) + bytes + NUL; a sequence is
  ``uint32 count`` + its elements (a ``float64`` element aligned to 8, so an empty sequence
  carries no padding).

Writers publish with ``Publisher.publish(bytes)`` and readers take ``raw=True`` subscriptions;
``test_raw_cdr.py`` checks every writer byte for byte against ``serialize_message`` and every
reader against ``deserialize_message``. Nothing here imports rclpy.
"""
from __future__ import annotations

import struct
from typing import Sequence

import numpy as np
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.values import Setpoint

NS_PER_S = 1_000_000_000
_ENCAPSULATION_LE = b'\x00\x01\x00\x00'
_STAMP_LE = struct.Struct('<iI')
_U32_LE = struct.Struct('<I')


class _Writer:
    """Builds a CDR template: fields appended with the alignment rules, offsets recorded."""

    def __init__(self):
        self.buf = bytearray(_ENCAPSULATION_LE)
        self.padding: list[int] = []  # byte positions that are alignment padding

    @property
    def offset(self) -> int:
        return len(self.buf)

    def align(self, size: int) -> None:
        pad = (-(len(self.buf) - 4)) % size
        self.padding += range(len(self.buf), len(self.buf) + pad)
        self.buf += b'\x00' * pad

    def u32(self, value: int) -> int:
        self.align(4)
        at = len(self.buf)
        self.buf += _U32_LE.pack(value)
        return at

    def string(self, text: str) -> None:
        data = text.encode()
        self.u32(len(data) + 1)
        self.buf += data + b'\x00'

    def float64s(self, n: int) -> int:
        """A float64 sequence of ``n`` zeros; returns the offset of its first element."""
        self.u32(n)
        if n:
            self.align(8)
        at = len(self.buf)
        self.buf += b'\x00' * (8 * n)
        return at

    def stamp(self) -> int:
        at = len(self.buf)
        self.buf += _STAMP_LE.pack(0, 0)
        return at


def _packer(template: bytes, fields: Sequence[tuple[int, str]]) -> tuple[struct.Struct,
                                                                          tuple[bytes, ...]]:
    """One ``struct.Struct`` that writes a whole message: ``fields`` ((offset, format), in
    order) packed in, the template's bytes around them as its fixed ``s`` fields (returned
    too, for ``pack``: fixed, field values, fixed, ..., fixed). One ``pack`` of a message
    is several times cheaper than patching a copy of the template field by field."""
    fmt, pos, fixed = '<', 0, []
    for at, kind in fields:
        fmt += f'{at - pos}s{kind}'
        fixed.append(template[pos:at])
        pos = at + struct.calcsize('<' + kind)
    fixed.append(template[pos:])
    return struct.Struct(f'{fmt}{len(template) - pos}s'), tuple(fixed)


def _stamp_fields(stamp_ns: int) -> tuple[int, int]:
    return stamp_ns // NS_PER_S, stamp_ns % NS_PER_S


class JointStateWriter:
    """``sensor_msgs/JointState`` with fixed names and fixed sequence lengths, serialized.

    The bytes around the values (frame id, names, counts, padding) are laid out once;
    :meth:`serialize` packs them, the stamp and the values in one ``struct.pack``
    (:func:`_packer`).
    """

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int,
                 n_effort: int, frame_id: str = ''):
        w = _Writer()
        self._stamp_at = w.stamp()
        w.string(frame_id)
        w.u32(len(names))
        for name in names:
            w.string(name)
        self.lengths = (n_position, n_velocity, n_effort)
        #: Where each sequence's first value is (the C writers patch the template there).
        self.value_offsets = tuple(w.float64s(n) for n in self.lengths)
        self._template = bytes(w.buf)
        self.padding = tuple(w.padding)  # free bytes (rmw leaves them uninitialised)
        self._struct, self._fixed = _packer(
            self._template, [(self._stamp_at, 'iI')]
            + [(a, f'{n}d') for a, n in zip(self.value_offsets, self.lengths)])

    def serialize(self, stamp_ns: int, position=(), velocity=(), effort=()) -> bytes:
        """The message's CDR bytes; each value sequence must have its declared length."""
        n_p, n_v, n_e = self.lengths
        if len(position) != n_p or len(velocity) != n_v or len(effort) != n_e:
            got, n = next((len(x), n) for x, n in zip((position, velocity, effort),
                                                      self.lengths) if len(x) != n)
            raise ValueError(f'{got} values for a sequence of {n}')
        if type(position) is np.ndarray:
            position = position.tolist()
        if type(velocity) is np.ndarray:
            velocity = velocity.tolist()
        if type(effort) is np.ndarray:
            effort = effort.tolist()
        f0, f1, f2, f3, f4 = self._fixed
        return self._struct.pack(f0, stamp_ns // NS_PER_S, stamp_ns % NS_PER_S, f1,
                                 *position, f2, *velocity, f3, *effort, f4)


class Float64MultiArrayWriter:
    """``std_msgs/Float64MultiArray`` with a fixed one-dimension layout, serialized."""

    def __init__(self, label: str, size: int, stride: int):
        w = _Writer()
        w.u32(1)            # layout.dim: one MultiArrayDimension
        w.string(label)
        w.u32(size)
        w.u32(stride)
        w.u32(0)            # layout.data_offset
        self._data_at = w.float64s(size)
        self._n = size
        self._template = bytes(w.buf)
        self.padding = tuple(w.padding)

    def serialize(self, data: Sequence[float]) -> bytes:
        """The message's CDR bytes for ``data`` (exactly ``size`` values)."""
        if len(data) != self._n:
            raise ValueError(f'{len(data)} values for an array of {self._n}')
        buf = bytearray(self._template)
        buf[self._data_at:] = np.asarray(data, dtype='<f8').tobytes()
        return bytes(buf)


def _skeleton(buf: bytes, cuts) -> tuple[tuple[int, int, bytes], ...]:
    """The bytes of ``buf`` outside the ``(start, end)`` ranges in ``cuts`` (stamps,
    values, padding), as (start, end, bytes) segments: a layout's skeleton. Two buffers of one
    length with equal skeletons have the same layout, the offsets following from those bytes
    alone."""
    segments, at = [], 0
    for start, end in sorted(cuts):
        if start > at:
            segments.append((at, start, bytes(buf[at:start])))
        at = max(at, end)
    if len(buf) > at:
        segments.append((at, len(buf), bytes(buf[at:])))
    return tuple(segments)


def _same_skeleton(raw: bytes, length: int, segments) -> bool:
    """``raw`` has the layout whose length and :func:`_skeleton` are given."""
    if len(raw) != length:
        return False
    for start, end, skeleton in segments:
        if raw[start:end] != skeleton:
            return False
    return True


class SetpointWriter:
    """One joint's set-point as the one-joint, one-point ``trajectory_msgs/JointTrajectory``
    of ``conversions.setpoint_msg``, serialized: the stamp, the four values (position,
    velocity, acceleration, feed-forward effort) and ``time_from_start`` (the validity)
    are packed into a template's layout; :meth:`fields` reads them back from a message of
    exactly this layout."""

    def __init__(self, joint: str):
        w = _Writer()
        self._stamp_at = w.stamp()
        w.string('')                   # header.frame_id
        w.u32(1)                       # joint_names
        w.string(joint)
        w.u32(1)                       # points
        self._values_at = [w.float64s(1) for _ in range(4)]
        w.align(4)
        self._duration_at = w.stamp()  # time_from_start: int32 sec, uint32 nanosec
        self._template = bytes(w.buf)
        self.padding = tuple(w.padding)
        # Skeleton: every byte but the stamp, the values, the duration and the padding (rmw
        # leaves the padding uninitialised).
        self._segments = _skeleton(
            self._template, [(self._stamp_at, self._stamp_at + 8),
                             (self._duration_at, self._duration_at + 8)]
            + [(at, at + 8) for at in self._values_at] + [(i, i + 1) for i in self.padding])
        self._length = len(self._template)
        self._struct, self._fixed = _packer(
            self._template, [(self._stamp_at, 'iI')] + [(at, 'd') for at in self._values_at]
            + [(self._duration_at, 'iI')])

    def serialize(self, sp: Setpoint) -> bytes:
        """The CDR bytes of ``conversions.setpoint_msg(joint, sp)`` (one ``struct.pack``:
        :func:`_packer`)."""
        f0, f1, f2, f3, f4, f5, f6 = self._fixed
        t, valid = sp.stamp_ns, sp.valid_for_ns
        return self._struct.pack(f0, t // NS_PER_S, t % NS_PER_S, f1, sp.position_rad, f2,
                                 sp.velocity_rad_s, f3, sp.acceleration_rad_s2, f4,
                                 sp.feedforward_nm, f5, valid // NS_PER_S, valid % NS_PER_S,
                                 f6)

    def fields(self, raw: bytes) -> tuple[int, tuple[float, float, float, float], int] | None:
        """(stamp [ns], the four values, validity [ns]) of a message with exactly this
        layout (this joint, one point, one value per sequence, empty frame id, little
        endian); None for any other message (decode that one in full)."""
        if not _same_skeleton(raw, self._length, self._segments):
            return None
        sec, nanosec = _STAMP_LE.unpack_from(raw, self._stamp_at)
        d_sec, d_nanosec = _STAMP_LE.unpack_from(raw, self._duration_at)
        values = tuple(_F64_LE.unpack_from(raw, at)[0] for at in self._values_at)
        return sec * NS_PER_S + nanosec, values, d_sec * NS_PER_S + d_nanosec

    def layout(self) -> tuple:
        """(length, skeleton segments, stamp offset, the four values' offsets, validity
        offset): what a compiled reader of this layout needs."""
        return (self._length, self._segments, self._stamp_at, tuple(self._values_at),
                self._duration_at)


# --- readers -------------------------------------------------------------------------------

_CDR_BE = struct.Struct('>iI')
_CDR_LE = _STAMP_LE
_U32_BE = struct.Struct('>I')
_F64_LE, _F64_BE = struct.Struct('<d'), struct.Struct('>d')


def _little_endian(raw: bytes) -> bool:
    """True for plain CDR little endian (``00 01``), False for big endian (``00 00``).
    :raises ValueError: on any other encapsulation (parameter lists, XCDR2: not what rmw
        sends for these messages, and laid out otherwise)."""
    if len(raw) < 4 or raw[0] != 0 or raw[1] > 1:
        raise ValueError(f'not a plain CDR encapsulation: {bytes(raw[:2]).hex() or "none"}')
    return raw[1] == 1


def header_stamp_ns_from_cdr(raw: bytes) -> int:
    """``header.stamp`` [ns] of a serialized message whose first field is a
    ``std_msgs/Header`` (JointState, JointTrajectory, ...), without deserializing it.

    CDR: a 4-byte encapsulation header (byte 1: 1 = little endian, 0 = big endian), then
    ``int32 sec``, ``uint32 nanosec``. For a subscription created with ``raw=True`` that only
    needs the stamp of most messages (the master skips 4 of 5 ``/joint_states`` between task
    ticks); decode the rest with ``rclpy.serialization.deserialize_message``.
    :raises InvalidInputError: on a buffer too short to hold a header stamp, or not plain CDR.
    """
    if len(raw) < 12:
        raise InvalidInputError(f'serialized message of {len(raw)} bytes has no header stamp')
    try:
        little = _little_endian(raw)
    except ValueError as err:
        raise InvalidInputError(f'serialized message: {err}') from err
    sec, nanosec = (_CDR_LE if little else _CDR_BE).unpack_from(raw, 4)
    return sec * NS_PER_S + nanosec


class _Stamp:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec: int, nanosec: int):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ('stamp',)

    def __init__(self, stamp: _Stamp):
        self.stamp = stamp


class _Float64Seq:
    """A read-only float64 sequence inside a CDR buffer (len, index, iteration)."""

    __slots__ = ('_raw', '_fmt', '_off', '_n')

    def __init__(self, raw: bytes, fmt: struct.Struct, off: int, n: int):
        self._raw, self._fmt, self._off, self._n = raw, fmt, off, n

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int) -> float:
        if not 0 <= i < self._n:
            raise IndexError(i)
        return self._fmt.unpack_from(self._raw, self._off + 8 * i)[0]

    def __iter__(self):
        return (self[i] for i in range(self._n))

    def __array__(self, dtype=None, copy=None):
        """``np.array(seq)``: the float64 values, copied out of the buffer at once (not
        element by element through ``__getitem__``)."""
        values = np.frombuffer(self._raw, dtype='<f8' if self._fmt is _F64_LE else '>f8',
                               count=self._n, offset=self._off).astype(np.float64)
        return values if dtype is None else values.astype(dtype, copy=False)


class JointStateView:
    """The fields of a serialized ``sensor_msgs/JointState`` a slave reads, without
    deserializing the message (deserializing costs more than the whole tick).

    Duck-types the message: ``header.stamp.sec/nanosec``, ``name`` (a list), ``position``,
    ``velocity``, ``effort`` (lazy float64 sequences: ``len`` and indexing, bit-identical
    values). The layout of the names is parsed once and reused while the bytes from the
    frame id to the last name are unchanged (``cache``: a dict the caller keeps).
    Stricter than rmw's deserializer in four ways, each a malformed message: an
    encapsulation other than plain CDR, a string whose last byte is not its NUL or that holds
    another NUL, a name that is not UTF-8 (rclpy would substitute U+FFFD).
    :raises InvalidInputError: on a truncated or malformed buffer.
    """

    __slots__ = ('header', 'name', 'position', 'velocity', 'effort')

    def __init__(self, raw: bytes, cache: dict):
        try:
            self._parse(raw, cache)
        except (struct.error, IndexError, UnicodeDecodeError, ValueError) as err:
            raise InvalidInputError(f'malformed serialized JointState: {err}') from err

    def _parse(self, raw: bytes, cache: dict) -> None:
        little = _little_endian(raw)
        u32 = _U32_LE if little else _U32_BE
        f64 = _F64_LE if little else _F64_BE
        sec, nanosec = (_CDR_LE if little else _CDR_BE).unpack_from(raw, 4)
        self.header = _Header(_Stamp(sec, nanosec))
        key = cache.get('key')
        if key is not None and raw[12:12 + len(key)] == key and cache['little'] == little:
            names, o = cache['names'], cache['after_names']
        else:
            names, o = self._names(raw, u32)
            cache.update(key=raw[12:4 + o], names=names, after_names=o, little=little)
        self.name = names
        seqs = []
        for _ in range(3):  # position, velocity, effort
            o = (o + 3) & ~3
            n = u32.unpack_from(raw, 4 + o)[0]
            o += 4
            if n:
                o = (o + 7) & ~7
            if 4 + o + 8 * n > len(raw):
                raise ValueError('sequence beyond the end of the buffer')
            seqs.append(_Float64Seq(raw, f64, 4 + o, n))
            o += 8 * n
        self.position, self.velocity, self.effort = seqs

    @staticmethod
    def _names(raw: bytes, u32: struct.Struct) -> tuple[list[str], int]:
        """The names and the payload offset just after them (CDR alignment from byte 4)."""
        o = 8
        length = u32.unpack_from(raw, 4 + o)[0]          # frame_id (length includes NUL)
        _terminated(raw, 4 + o + 4, length)
        o += 4 + length
        o = (o + 3) & ~3
        count = u32.unpack_from(raw, 4 + o)[0]
        o += 4
        names = []
        for _ in range(count):
            o = (o + 3) & ~3
            length = u32.unpack_from(raw, 4 + o)[0]
            _terminated(raw, 4 + o + 4, length)
            names.append(raw[4 + o + 4:4 + o + 4 + length - 1].decode())
            o += 4 + length
        return names, o


def _terminated(raw: bytes, start: int, length: int) -> None:
    """A CDR string of ``length`` bytes at ``start``: within the buffer, NUL its last byte
    and no other (rmw would cut the string at an inner one).
    :raises ValueError: otherwise."""
    if start + length > len(raw):
        raise ValueError('string beyond the end of the buffer')
    if length < 1 or raw[start + length - 1] != 0:  # 0: not even the NUL
        raise ValueError('string without its terminating NUL')
    if raw.find(b'\0', start, start + length - 1) >= 0:
        raise ValueError('string with a NUL inside')


class JointEntry:
    """One joint's entry of a ``JointState`` (see :class:`JointEntryReader`).

    ``position``, ``velocity``, ``effort``: the joint's value in each sequence, or None where
    the sequence is too short to hold it (or the joint is not named: ``index`` None).
    """

    __slots__ = ('stamp_ns', 'names', 'counts', 'index', 'position', 'velocity', 'effort')

    def __init__(self, stamp_ns: int, names: list[str], counts: tuple[int, int, int],
                 index: int | None, position: float | None, velocity: float | None,
                 effort: float | None):
        self.stamp_ns, self.names, self.counts, self.index = stamp_ns, names, counts, index
        self.position, self.velocity, self.effort = position, velocity, effort


class JointEntryReader:
    """One joint's position, velocity and effort out of serialized ``JointState`` messages.

    The loop's messages keep one layout: the sim's ``/joint_states`` and a slave's effort
    command differ from one step to the next only in the stamp and the float64 values. The
    first message of a layout is parsed in full (:class:`JointStateView`) and its skeleton
    kept: every byte that is neither the stamp nor a value (encapsulation, frame id, names,
    counts, padding). A later message of the same length whose skeleton is byte-identical
    has the same layout (the offsets follow from those bytes alone), so its stamp and the
    joint's three values are read at the known offsets, several times faster than the full
    parse. Any other message (other names or counts, other padding bytes, the other
    byte order, a truncated one) takes the full parse and becomes the known layout.

    :raises InvalidInputError: on a truncated or malformed buffer.
    """

    def __init__(self, joint: str):
        self.joint = joint
        self._view_cache: dict = {}
        self._length = -1
        self._segments: tuple[tuple[int, int, bytes], ...] = ()
        self._known: tuple = ()
        #: Layouts learned so far (a new one changes :meth:`layout`).
        self.learned = 0

    def layout(self) -> tuple | None:
        """(length, skeleton segments, the joint's (position, velocity, effort) offsets,
        None where absent) of the known layout, or None: what a compiled reader needs."""
        if self._length < 0:
            return None
        return self._length, self._segments, self._known[5]

    def read(self, raw: bytes) -> JointEntry:
        if not _same_skeleton(raw, self._length, self._segments):
            return self._learn(raw)
        stamp, f64, names, counts, index, (at_p, at_v, at_e) = self._known
        sec, nanosec = stamp.unpack_from(raw, 4)
        return JointEntry(sec * NS_PER_S + nanosec, names, counts, index,
                          None if at_p is None else f64.unpack_from(raw, at_p)[0],
                          None if at_v is None else f64.unpack_from(raw, at_v)[0],
                          None if at_e is None else f64.unpack_from(raw, at_e)[0])

    def _learn(self, raw: bytes) -> JointEntry:
        view = JointStateView(raw, self._view_cache)
        seqs = (view.position, view.velocity, view.effort)
        names = view.name
        index = names.index(self.joint) if self.joint in names else None
        offsets = tuple(None if index is None or index >= s._n else s._off + 8 * index
                        for s in seqs)
        little = raw[1] == 1
        self.learned += 1
        self._length = len(raw)  # skeleton: all but the stamp (4..12) and the values
        self._segments = _skeleton(raw, [(4, 12)] + [(s._off, s._off + 8 * s._n) for s in seqs])
        self._known = (_CDR_LE if little else _CDR_BE, _F64_LE if little else _F64_BE,
                       list(names), tuple(s._n for s in seqs), index, offsets)
        stamp = view.header.stamp
        p, v, e = (None if at is None else s[index] for s, at in zip(seqs, offsets))
        return JointEntry(stamp.sec * NS_PER_S + stamp.nanosec, list(names),
                          self._known[3], index, p, v, e)
