"""The joint sensor model: motor-side encoder quantisation and optional seeded noise.

A motor encoder of N counts per motor revolution behind a gear of ratio η resolves the link
angle in steps of 2π/(N·η). Noise is Gaussian, drawn from a seeded generator, so two runs
with the same seed read the same values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class SensorModel:
    """Quantisation steps per joint [rad] (0 = none) and noise standard deviations."""

    position_step_rad: np.ndarray
    position_noise_rad: float = 0.0
    velocity_noise_rad_s: float = 0.0
    seed: int = 0

    @classmethod
    def from_encoders(cls, counts_per_rev: np.ndarray, gear_ratio: np.ndarray, *,
                      quantise: bool = True, position_noise_rad: float = 0.0,
                      velocity_noise_rad_s: float = 0.0, seed: int = 0) -> 'SensorModel':
        """Steps 2π/(N·η) from motor-side encoder counts and gear ratios."""
        steps = 2.0 * math.pi / (np.asarray(counts_per_rev, float) * np.asarray(gear_ratio))
        return cls(steps if quantise else np.zeros_like(steps), position_noise_rad,
                   velocity_noise_rad_s, seed)


class Sensor:
    """Reads (q, v) through a :class:`SensorModel`."""

    def __init__(self, model: SensorModel):
        self.model = model
        self._rng = np.random.default_rng(model.seed)
        self._quantised = np.flatnonzero(np.asarray(model.position_step_rad) > 0)
        self._steps = np.asarray(model.position_step_rad, float)[self._quantised]

    def read(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured (position, velocity) for the true (q, v)."""
        m = self.model
        if m.position_noise_rad:
            q = q + self._rng.normal(0.0, m.position_noise_rad, q.shape)
        if m.velocity_noise_rad_s:
            v = v + self._rng.normal(0.0, m.velocity_noise_rad_s, v.shape)
        q = np.array(q, float)  # (read every step: only the quantised joints are touched)
        q[self._quantised] = np.rint(q[self._quantised] / self._steps) * self._steps
        return q, v
