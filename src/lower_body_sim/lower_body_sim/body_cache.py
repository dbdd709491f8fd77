"""What the physics read since its last step and the shaping terms prepared for the next.

One owner, :class:`BodyCache`: the physics fills and forgets it, and the nominal step in C
(``_nominalstep.c``) reads and refills it through the same API. Its arrays are handed in
at construction and never replaced: a cache belongs to one set of driven joints (``d_idx``,
``K`` m×m, ``c`` m); when the driven joints change, the physics retires the old cache
(never current again, so whoever still holds it takes the Python path) and makes a new one.
"""
from __future__ import annotations

import numpy as np
from lower_body_sim.loop_state import twin


class BodyCache:
    """The reference of ``_simloop.BodyCache``."""

    __slots__ = ('_q', '_v', '_d_idx', '_k', '_c', '_fresh', '_ready', '_retired')

    def __init__(self, q: np.ndarray, v: np.ndarray, d_idx: np.ndarray, k: np.ndarray,
                 c: np.ndarray):
        n, m = len(q), len(d_idx)
        if not (_is(q, np.float64, (n,)) and _is(v, np.float64, (n,))
                and _is(d_idx, np.int64, (m,)) and _is(k, np.float64, (m, m))
                and _is(c, np.float64, (m,)) and m <= n
                and all(0 <= i < n for i in d_idx.tolist())):
            raise TypeError('BodyCache: q, v of n float64, d_idx of m int64 in [0, n), '
                            'K float64 m x m, c float64 m')
        self._q, self._v, self._d_idx, self._k, self._c = q, v, d_idx, k, c
        self._fresh = self._ready = self._retired = False

    q = property(lambda self: self._q, doc='positions read since the last step')
    v = property(lambda self: self._v, doc='velocities read since the last step')
    d_idx = property(lambda self: self._d_idx, doc='the driven joints')
    k = property(lambda self: self._k, doc="the shaping's K")
    c = property(lambda self: self._c, doc="the shaping's c")
    retired = property(lambda self: self._retired, doc='replaced by another cache')

    @property
    def fresh(self) -> bool:
        """q, v are current."""
        return self._fresh

    @fresh.setter
    def fresh(self, value) -> None:
        self._fresh = bool(value) and not self._retired

    @property
    def ready(self) -> bool:
        """K, c are current."""
        return self._ready

    @ready.setter
    def ready(self, value) -> None:
        self._ready = bool(value) and not self._retired

    def forget(self) -> None:
        """The state changed (a step, a reset): nothing current."""
        self._fresh = self._ready = False

    def retire(self) -> None:
        """The driven joints changed: never current again."""
        self.forget()
        self._retired = True


def _is(a, dtype, shape) -> bool:
    return (type(a) is np.ndarray and a.dtype == dtype and a.shape == shape
            and a.flags.c_contiguous and (a.flags.writeable or dtype == np.int64))


def make_body_cache(n: int, d_idx: np.ndarray):
    """A new cache of the process's twin (``loop_state``) for n joints, d_idx driven."""
    d = np.ascontiguousarray(d_idx, dtype=np.int64)
    m = d.size
    return twin(BodyCache, 'BodyCache')(np.zeros(n), np.zeros(n), d, np.zeros((m, m)),
                                        np.zeros(m))
