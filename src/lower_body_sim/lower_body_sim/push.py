"""Pushes on the pelvis: a schedule of horizontal forces in the world frame (no pybullet).

A push is a constant horizontal force of ``force_n`` (N) in the heading ``direction_deg``
(0: +x, forward; 90: +y, to the robot's left), applied from ``start_s`` for ``duration_s``
of sim time at the pelvis's centre of mass; its impulse is force × duration (N·s). The sim
applies the schedule's force at every step whose start lies in a push's window
(docs/walking.md, "Pushes").
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from lower_body_msgs_py.errors import ConfigError


@dataclass(frozen=True, slots=True)
class Push:
    """One push: from ``start_s`` for ``duration_s`` [s, sim time], ``force_n`` [N] in the
    horizontal heading ``direction_deg`` [deg, 0 = +x, 90 = +y]."""

    start_s: float
    duration_s: float
    force_n: float
    direction_deg: float = 0.0

    @property
    def force_world_n(self) -> np.ndarray:
        """The force vector in the world (N)."""
        a = math.radians(self.direction_deg)
        return self.force_n * np.array([math.cos(a), math.sin(a), 0.0])

    @property
    def impulse_n_s(self) -> float:
        """|∫ F dt| (N·s)."""
        return self.force_n * self.duration_s


class PushSchedule:
    """Pushes in sim time; :meth:`force_at` sums those whose window holds ``t_s``."""

    def __init__(self, pushes: Sequence[Push] = ()) -> None:
        self.pushes = tuple(pushes)
        self._zero = np.zeros(3)

    def __bool__(self) -> bool:
        return bool(self.pushes)

    def force_at(self, t_s: float) -> np.ndarray:
        """The horizontal force (N, world) on the pelvis at sim time ``t_s``: every push with
        start_s <= t_s < start_s + duration_s (compared at 1e-9 s, so a window of whole
        steps covers exactly that many steps)."""
        total = self._zero
        for p in self.pushes:
            if p.start_s - 1e-9 <= t_s < p.start_s + p.duration_s - 1e-9:
                total = total + p.force_world_n
        return total


def push_schedule(start_s: Sequence[float], duration_s: Sequence[float],
                  force_n: Sequence[float], direction_deg: Sequence[float],
                  source: str = 'push') -> PushSchedule:
    """The schedule of parallel lists (one entry per push; entries with a force of 0 are no
    push, so the lists' default [0.0] means none). ConfigError on unequal lengths, a negative
    force or start, or a duration <= 0 for a push with a force."""
    lists = {'push_start_s': start_s, 'push_duration_s': duration_s,
             'push_force_n': force_n, 'push_direction_deg': direction_deg}
    n = len(force_n)
    for name, values in lists.items():
        if len(values) != n:
            raise ConfigError(source, name, f'{n} numbers, one per push (as push_force_n)',
                              list(values))
    pushes = []
    for s, d, f, a in zip(start_s, duration_s, force_n, direction_deg, strict=True):
        values = (s, d, f, a)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(source, 'push_*', 'finite numbers', list(values))
        if f < 0.0:
            raise ConfigError(source, 'push_force_n', 'forces >= 0 (the heading is '
                              'push_direction_deg)', list(force_n))
        if f == 0.0:
            continue
        if s < 0.0:
            raise ConfigError(source, 'push_start_s', 'sim times >= 0', list(start_s))
        if d <= 0.0:
            raise ConfigError(source, 'push_duration_s', 'durations > 0', list(duration_s))
        pushes.append(Push(float(s), float(d), float(f), float(a)))
    return PushSchedule(pushes)
