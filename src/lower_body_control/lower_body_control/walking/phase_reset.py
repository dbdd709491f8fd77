"""The gait's phase reset at touchdown: the walking pattern's clock re-synchronised with the
ground contacts the foot wrenches report.

The footstep plan is timed open loop: the pattern's clock is the gait's phase (one gait
period, two steps, per 2π; :meth:`lower_body_control.ground_walk.GroundWalkTask.phase`).
A phase reset at touchdown (the CPG's sensory feedback: G. Taga, Biol. Cybern. 73, 1995;
J. Nakanishi, J. Morimoto, G. Endo, G. Cheng, S. Schaal, M. Kawato, Robotics and
Autonomous Systems 47, 2004, who reset the oscillator's phase at heel strike) sets the
phase, at the instant a foot lands, to the phase of that foot's planned touchdown. Here a
landing detected at pattern time τ for a planned touchdown at τ_td means the pattern ran
e = τ − τ_td ahead of the robot (late landing: e > 0) or behind it (early landing: e < 0);
the reset delays the pattern's clock by ``gain`` · e (bounded by ``max_shift_s``), blended
in over ``blend_s`` (:meth:`GroundWalkTask.shift`), so the CoM and every remaining footstep
move in time with it. A landing further than ``window_s`` from any planned touchdown of that
foot (a scuff), or a second one for the same planned touchdown (a bounce), resets nothing.

Contact from the vertical force with hysteresis (:class:`.stabilizer.TouchdownDetector`),
its thresholds lower than the detector's defaults (the first touch, not the load transfer).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from lower_body_control.walking.stabilizer import TouchdownDetector
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import LEGS


@dataclass(frozen=True)
class PhaseResetParams:
    """The reset's gain (1: the whole timing error at once), its bound per touchdown [s],
    the window around a planned touchdown [s], the blend [s] and the contact thresholds
    [N]."""

    gain: float = 0.5
    max_shift_s: float = 0.03
    window_s: float = 0.06
    blend_s: float = 0.15
    on_n: float = 30.0
    off_n: float = 10.0

    def __post_init__(self) -> None:
        values = (self.gain, self.max_shift_s, self.window_s, self.blend_s, self.on_n,
                  self.off_n)
        if not (all(math.isfinite(v) for v in values) and 0.0 < self.gain <= 1.0
                and 0.0 < self.max_shift_s and 0.0 < self.window_s and self.blend_s > 0.0
                and self.on_n > self.off_n >= 0.0
                and 1.875 * self.max_shift_s / self.blend_s < 0.5):
            raise InvalidInputError(f'bad phase-reset parameters {self}: need 0 < gain <= 1, '
                                    'a bound, a window and a blend > 0, on_n > off_n >= 0, '
                                    'and a bound the blend spreads to less than half the '
                                    "clock's rate (1.875 max_shift_s / blend_s < 0.5)")


@dataclass
class PhaseReset:
    """Touchdowns against the ``planned`` touchdown times (side -> pattern times), feet on
    the ground at the start. ``events`` lists (task time, side, timing error e [s], the
    delay commanded [s])."""

    planned: dict
    params: PhaseResetParams = field(default_factory=PhaseResetParams)
    events: list = field(default_factory=list)

    def __post_init__(self) -> None:
        p = self.params
        self._detectors = {side: TouchdownDetector(p.on_n, p.off_n, in_contact=True)
                           for side in LEGS}
        self._planned = {side: np.asarray(sorted(self.planned[side]), float) for side in LEGS}
        self._used: set[tuple[str, int]] = set()  # planned touchdowns already answered

    @classmethod
    def of_plan(cls, plan, params: PhaseResetParams | None = None) -> PhaseReset:
        """For a :class:`.footsteps.FootstepPlan`: each swing's touchdown."""
        return cls({side: [s.touchdown_s for s in plan.swings if s.side == side]
                    for side in LEGS}, params or PhaseResetParams())

    def update(self, t_s: float, pattern_s: float, delay_s: float,
               force_z_n: dict) -> float | None:
        """Feed the feet's vertical forces [N] read at task time ``t_s`` (pattern time
        ``pattern_s``, the pattern's delay ``delay_s`` then); returns the new delay to
        blend to after a touchdown that resets the phase, else None."""
        command = None
        for side in LEGS:
            if self._detectors[side].update(t_s, float(force_z_n[side])) != 'touchdown':
                continue
            times = self._planned[side]
            if not times.size:
                continue
            k = int(np.argmin(np.abs(times - pattern_s)))
            error = float(pattern_s - times[k])
            if abs(error) > self.params.window_s or (side, k) in self._used:
                continue  # a scuff, or a bounce after the touchdown already answered
            self._used.add((side, k))
            step = float(np.clip(self.params.gain * error, -self.params.max_shift_s,
                                 self.params.max_shift_s))
            command = (delay_s if command is None else command) + step
            self.events.append((t_s, side, error, command))
        return command
