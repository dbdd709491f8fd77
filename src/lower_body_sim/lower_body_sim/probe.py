"""Loop-timing probe of the sim: steps per wall second and sensor -> command latency.

The sim stamps the wall time (``time.perf_counter_ns``) at which it published step k and the
time at which the last driven joint's command stamped k arrived; the difference is the
sensor -> command latency of step k (sim -> slaves -> sim, the master's set-point included
when the slaves wait for it). No rclpy here; the sim node reports :meth:`StepProbe.values`
in its ``/diagnostics``.
"""
from __future__ import annotations

import time

import numpy as np
from lower_body_sim.loop_state import twin

_RING = 64            # steps kept in flight (a command older than that is not timed)
_SAMPLES = 1 << 16    # latency samples kept (a ring of the newest)
_RECENT = 4096        # the newest samples the diagnostics' percentiles are taken over


class ProbeRing:
    """The probe's state: publish and answer times of the last :data:`_RING` steps and the
    latency samples (into ``at_ns``, ``lat_ns``: int64 arrays handed in, never replaced).

    The reference of ``_simloop.ProbeRing``, on which the C effort gate and the C step
    work. Times are passed in (``time.perf_counter_ns``'s clock; the C parts read the
    same clock, ``CLOCK_MONOTONIC``).
    """

    __slots__ = ('_n_driven', '_dt_ns', '_at_ns', '_lat_ns', '_pub_ns', '_step_of',
                 '_answers', '_samples', '_first_step', '_first_wall_ns', '_last_step',
                 '_last_wall_ns')

    def __init__(self, n_driven: int, dt_ns: int, at_ns: np.ndarray, lat_ns: np.ndarray):
        if dt_ns <= 0:
            raise ValueError('ProbeRing: dt_ns > 0')
        if not (at_ns.dtype == lat_ns.dtype == np.int64 and at_ns.ndim == lat_ns.ndim == 1
                and len(at_ns) == len(lat_ns) > 0):
            raise TypeError('ProbeRing: two int64 arrays of one length')
        self._n_driven, self._dt_ns = int(n_driven), int(dt_ns)
        self._at_ns, self._lat_ns = at_ns, lat_ns
        self._pub_ns = [0] * _RING
        self._step_of = [-1] * _RING
        self._answers = [0] * _RING
        self._samples = 0
        self._first_step, self._first_wall_ns = -1, 0
        self._last_step, self._last_wall_ns = -1, 0

    n_driven = property(lambda self: self._n_driven, doc='answers per step')
    dt_ns = property(lambda self: self._dt_ns, doc='the step [ns]')
    at_ns = property(lambda self: self._at_ns, doc="the samples' publish times")
    lat_ns = property(lambda self: self._lat_ns, doc="the samples' latencies")
    samples = property(lambda self: self._samples, doc='latency samples taken')
    first_step = property(lambda self: self._first_step, doc='first step published')
    first_wall_ns = property(lambda self: self._first_wall_ns, doc='its time')
    last_step = property(lambda self: self._last_step, doc='last step published')
    last_wall_ns = property(lambda self: self._last_wall_ns, doc='its time')

    def published(self, step: int, now_ns: int) -> None:
        """Step ``step`` was published at ``now_ns`` (a re-send keeps the first time); a
        negative step is none (-1 marks a slot never published)."""
        if step < 0:
            return
        slot = step % _RING
        if self._step_of[slot] == step:
            return
        self._step_of[slot], self._pub_ns[slot], self._answers[slot] = step, now_ns, 0
        if self._first_step < 0:
            self._first_step, self._first_wall_ns = step, now_ns
        self._last_step, self._last_wall_ns = step, now_ns

    def answered(self, stamp_ns: int, now_ns: int) -> None:
        """A command stamped ``stamp_ns`` arrived at ``now_ns``; the step's last answer
        takes a latency sample. A command stamped before step 0 answers no step."""
        step = stamp_ns // self._dt_ns
        if step < 0:
            return
        slot = step % _RING
        if self._step_of[slot] != step:
            return
        self._answers[slot] += 1
        if self._answers[slot] == self._n_driven:
            k = self._samples % len(self._lat_ns)
            self._at_ns[k] = self._pub_ns[slot]
            self._lat_ns[k] = now_ns - self._pub_ns[slot]
            self._samples += 1

    def ring(self) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]:
        """(step numbers, publish times, answer counts) of the ring's slots."""
        return tuple(self._step_of), tuple(self._pub_ns), tuple(self._answers)


class StepProbe:
    """Latency statistics and the probe's file over a :class:`ProbeRing` (the process's
    twin, ``loop_state``), stamped with ``time.perf_counter_ns``."""

    def __init__(self, n_driven: int, dt_ns: int):
        self.n_driven = n_driven
        self.dt_ns = dt_ns
        self._lat_ns = np.zeros(_SAMPLES, dtype=np.int64)
        self._at_ns = np.zeros(_SAMPLES, dtype=np.int64)
        self.ring = twin(ProbeRing, 'ProbeRing')(n_driven, dt_ns, self._at_ns, self._lat_ns)

    samples = property(lambda self: self.ring.samples)
    first_step = property(lambda self: self.ring.first_step)
    first_wall_ns = property(lambda self: self.ring.first_wall_ns)
    last_step = property(lambda self: self.ring.last_step)
    last_wall_ns = property(lambda self: self.ring.last_wall_ns)

    def published(self, step: int) -> None:
        """Step ``step`` was published now (a re-send keeps the first time)."""
        self.ring.published(step, time.perf_counter_ns())

    def answered(self, stamp_ns: int) -> None:
        """A command stamped ``stamp_ns`` arrived now (one per driven joint and step)."""
        self.ring.answered(stamp_ns, time.perf_counter_ns())

    def save(self, path: str) -> None:
        """Write the kept samples (publish wall time [ns], latency [ns]) as ``.npz``."""
        n = min(self.samples, _SAMPLES)
        order = np.argsort(self._at_ns[:n], kind='stable')
        np.savez(path, published_ns=self._at_ns[:n][order], latency_ns=self._lat_ns[:n][order],
                 first_step=self.first_step, first_wall_ns=self.first_wall_ns,
                 last_step=self.last_step, last_wall_ns=self.last_wall_ns)

    def steps_per_s(self) -> float:
        """Steps published per wall second since the first one."""
        wall = (self.last_wall_ns - self.first_wall_ns) * 1e-9
        return (self.last_step - self.first_step) / wall if wall > 0 else 0.0

    def values(self) -> dict[str, str]:
        """Diagnostics key/values: wall clock, steps/s, latency p50/p99/max [µs]."""
        out = {'wall_s': f'{self.last_wall_ns * 1e-9:.6f}',
               'probe_step': str(self.last_step),
               'steps_per_wall_s': f'{self.steps_per_s():.1f}',
               'latency_samples': str(self.samples)}
        n = min(self.samples, _SAMPLES)
        if n:  # over the newest _RECENT steps (every 0.5 s in the sim's loop: kept short)
            k = self.samples % _SAMPLES
            newest = np.arange(k - min(n, _RECENT), k) % _SAMPLES
            lat = self._lat_ns[newest] * 1e-3
            p50, p99 = np.percentile(lat, [50, 99])
            out.update(latency_p50_us=f'{p50:.1f}', latency_p99_us=f'{p99:.1f}',
                       latency_max_us=f'{lat.max():.1f}')
        return out
