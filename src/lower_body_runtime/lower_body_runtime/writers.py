"""The writers a reader takes samples from: a set of allowed publisher GIDs, checked per
sample at the take, and the take that gives the GID on the pure-Python path.

:class:`PyWriterSet` is the reference; ``_writers.WriterSet`` (``_writers.c``) its compiled
twin, which the compiled takes (``_rclhot``, ``_rxcalls``, the slave's ``_fasttick``) check
without Python. Both drop and count a sample of any other writer, list the first
:data:`MAX_FOREIGN` such writers with their counts, and wake the node's Python once per new
one (the graph is looked at then, not per sample; :mod:`lower_body_runtime.senders`).

A reader is restricted by :func:`restrict`; every take of the stack's executor then checks
it: ``_rclhot.take``/``serve``, the receive-thread readers, and on the Python path
:func:`take_checked`, which takes through rcl (ctypes) with the message info rclpy's
``take_message`` does not return, the publisher's GID (rmw's 16 bytes, the same bytes as
``endpoint_gid`` of ``Node.get_publishers_info_by_topic``).
"""
from __future__ import annotations

import ctypes
import threading
from pathlib import Path

from lower_body_runtime import acceleration

try:
    from lower_body_runtime import _writers
except ImportError:  # not built: the Python twin, and the Python takes
    _writers = None

GID_SIZE = 16
MAX_ALLOWED = 8
MAX_FOREIGN = 16
#: The attribute of an rclpy subscription holding its writer set (set by :func:`restrict`).
_ATTR = 'lower_body_writers'


class PyWriterSet:
    """The allowed writers of one reader, and the foreign ones seen (the reference of
    ``_writers.WriterSet``, same methods and counts)."""

    def __init__(self):
        self._allowed: tuple[bytes, ...] = ()
        self._foreign: dict[bytes, int] = {}  # in the order first seen
        self._counts = [0, 0, 0, 0]  # accepted, dropped, dropped unlisted, wakes
        self._wake = None
        self._lock = threading.Lock()

    def set_allowed(self, gids) -> None:
        allowed: list[bytes] = []
        for gid in gids:
            _check_gid(gid)
            if gid in allowed:
                continue
            if len(allowed) == MAX_ALLOWED:
                raise ValueError('at most 8 allowed writers')
            allowed.append(gid)
        with self._lock:
            self._allowed = tuple(allowed)
            self._foreign = {g: n for g, n in self._foreign.items() if g not in allowed}

    def admit(self, gid: bytes) -> bool:
        _check_gid(gid)
        wake = None
        with self._lock:
            ok = gid in self._allowed
            if ok:
                self._counts[0] += 1
            else:
                self._counts[1] += 1
                if gid in self._foreign:
                    self._foreign[gid] += 1
                elif len(self._foreign) < MAX_FOREIGN:
                    self._foreign[gid] = 1
                    self._counts[3] += 1
                    wake = self._wake
                else:
                    self._counts[2] += 1
        if wake is not None:
            wake()
        return ok

    def allowed(self) -> tuple[bytes, ...]:
        return self._allowed

    def foreign(self) -> tuple[tuple[bytes, int], ...]:
        with self._lock:
            return tuple(self._foreign.items())

    def set_wake(self, trigger) -> None:
        """``trigger()`` is called at a new foreign writer (None: nothing)."""
        self._wake = trigger

    @property
    def counts(self) -> tuple[int, int, int, int]:
        """(accepted, dropped, dropped of unlisted writers, wakes)"""
        return tuple(self._counts)


def _check_gid(gid) -> None:
    if not isinstance(gid, bytes) or len(gid) != GID_SIZE:
        raise ValueError('a GID is 16 bytes')


def compiled_available() -> bool:
    return _writers is not None and acceleration.compiled()


def make_writer_set():
    """The compiled set where it is built and the process runs compiled, else the twin."""
    return _writers.WriterSet() if compiled_available() else PyWriterSet()


def is_compiled(writers) -> bool:
    return _writers is not None and isinstance(writers, _writers.WriterSet)


def api():
    """The capsule the compiled takes are bound to (None where not built)."""
    return None if _writers is None else _writers.API


def set_wake(writers, guard) -> None:
    """Wake ``guard`` (an rclpy guard condition; None: nothing) at a new foreign writer."""
    if is_compiled(writers):
        writers.set_wake(None if guard is None else guard.handle.pointer)
    else:
        writers.set_wake(None if guard is None else guard.trigger)


def restrict(subscription, writers) -> None:
    """Take ``subscription``'s samples only from ``writers`` (before it is spun)."""
    setattr(subscription, _ATTR, writers)


def writers_of(subscription):
    """The writer set of ``subscription`` (None: it takes from anyone)."""
    return getattr(subscription, _ATTR, None)


# ---- the take with the publisher's GID over rcl (ctypes), for the Python path ----

class _Allocator(ctypes.Structure):
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):  # rcl_serialized_message_t
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _Gid(ctypes.Structure):  # rmw_gid_t
    _fields_ = [('implementation_identifier', ctypes.c_char_p),
                ('data', ctypes.c_uint8 * GID_SIZE)]


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64),
                ('publisher_gid', _Gid), ('from_intra_process', ctypes.c_bool)]


_RCL_RET_OK = 0
_RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401


class _RclTake:
    """rcl_take_serialized_message with its message info, one buffer (under a lock)."""

    def __init__(self):
        import rclpy
        lib = Path(rclpy.__file__).resolve().parents[3]  # <prefix>/lib/python3.x/site-packages
        self._rcl = ctypes.CDLL(str(lib / 'librcl.so'))
        rcutils = ctypes.CDLL(str(lib / 'librcutils.so'))
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_uint8_array_init.argtypes = [
            ctypes.POINTER(_Uint8Array), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
        self._rcl.rcl_take_serialized_message.argtypes = [
            ctypes.c_void_p, ctypes.POINTER(_Uint8Array), ctypes.POINTER(_MessageInfo),
            ctypes.c_void_p]
        self._reset_error = rcutils.rcutils_reset_error  # rcl_reset_error is a macro of it
        self._buffer = _Uint8Array()
        allocator = rcutils.rcutils_get_default_allocator()
        if rcutils.rcutils_uint8_array_init(ctypes.byref(self._buffer), 256,
                                            ctypes.byref(allocator)) != _RCL_RET_OK:
            raise MemoryError('rcutils_uint8_array_init')
        self._info = _MessageInfo()
        self._lock = threading.Lock()

    def __call__(self, pointer: int):
        """(bytes, gid, info dict as rclpy's take gives it) of one message, or None."""
        with self._lock:
            info = self._info
            ret = self._rcl.rcl_take_serialized_message(pointer, ctypes.byref(self._buffer),
                                                        ctypes.byref(info), None)
            if ret != _RCL_RET_OK:
                self._reset_error()
                if ret == _RCL_RET_SUBSCRIPTION_TAKE_FAILED:
                    return None
                raise RuntimeError(f'rcl_take_serialized_message failed ({ret})')
            data = ctypes.string_at(self._buffer.buffer, self._buffer.buffer_length)
            return data, bytes(info.publisher_gid.data), {
                'source_timestamp': info.source_timestamp,
                'received_timestamp': info.received_timestamp,
                'publication_sequence_number': info.publication_sequence_number,
                'reception_sequence_number': info.reception_sequence_number}


_take = None


def take_checked(subscription, writers):
    """The next message of ``subscription`` whose writer ``writers`` admits, as rclpy's
    ``take_message`` returns it ((message or bytes, info) or None); samples of other
    writers are taken and dropped on the way."""
    global _take
    if _take is None:
        _take = _RclTake()
    with subscription.handle:
        while True:
            taken = _take(subscription.handle.pointer)
            if taken is None:
                return None
            data, gid, info = taken
            if writers.admit(gid):
                break
    if subscription.raw:
        return data, info
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, subscription.msg_type), info
