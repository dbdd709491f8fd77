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

_RING = 64            # steps kept in flight (a command older than that is not timed)
_SAMPLES = 1 << 16    # latency samples kept (a ring of the newest)
_RECENT = 4096        # the newest samples the diagnostics' percentiles are taken over


class StepProbe:
    """Publish and answer times of the last :data:`_RING` steps; latency statistics."""

    def __init__(self, n_driven: int, dt_ns: int):
        self.n_driven = n_driven
        self.dt_ns = dt_ns
        self._pub_ns = [0] * _RING
        self._step_of = [-1] * _RING
        self._answers = [0] * _RING
        self._lat_ns = np.zeros(_SAMPLES, dtype=np.int64)
        self._at_ns = np.zeros(_SAMPLES, dtype=np.int64)
        self.samples = 0
        self.first_step = -1
        self.first_wall_ns = 0
        self.last_step = -1
        self.last_wall_ns = 0

    def published(self, step: int) -> None:
        """Step ``step`` was published now (a re-send keeps the first time)."""
        slot = step % _RING
        if self._step_of[slot] == step:
            return
        now = time.perf_counter_ns()
        self._step_of[slot], self._pub_ns[slot], self._answers[slot] = step, now, 0
        if self.first_step < 0:
            self.first_step, self.first_wall_ns = step, now
        self.last_step, self.last_wall_ns = step, now

    def answered(self, stamp_ns: int) -> None:
        """A command stamped ``stamp_ns`` arrived now (one per driven joint and step)."""
        step = stamp_ns // self.dt_ns
        slot = step % _RING
        if self._step_of[slot] != step:
            return
        self._answers[slot] += 1
        if self._answers[slot] == self.n_driven:
            k = self.samples % _SAMPLES
            self._at_ns[k] = self._pub_ns[slot]
            self._lat_ns[k] = time.perf_counter_ns() - self._pub_ns[slot]
            self.samples += 1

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
