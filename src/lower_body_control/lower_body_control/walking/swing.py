"""Swing-foot trajectories: lift, carry and place a sole between two footsteps.

Over the flight τ = (t − t_lift) / (t_touchdown − t_lift) ∈ [0, 1]:

* x, y and yaw follow the quintic smoothstep s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ from the lift-off
  footstep to the landing one (zero velocity and acceleration at both ends, as the paper's
  quintic set-points); the yaw takes the short way round;
* the sole's height is z(τ) = 64 h τ³ (1 − τ)³: zero height, vertical velocity and
  acceleration at lift-off and touchdown, its only maximum the clearance h at τ = ½.

Before lift-off and after touchdown the foot stands on its footstep. Positions are the
sole's centre in the world [m], the ground at z = 0; yaw [rad]; derivatives per second.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from lower_body_control.gait import smoothstep5
from lower_body_control.walking.footsteps import Swing
from lower_body_msgs_py.errors import InvalidInputError

#: Default swing clearance: the sole's height at mid-flight [m].
CLEARANCE_M = 0.04


def lift_profile(tau: float) -> tuple[float, float, float]:
    """64 τ³ (1 − τ)³ and its first two derivatives in τ (0 outside [0, 1]; peak 1 at ½)."""
    if tau <= 0.0 or tau >= 1.0:
        return 0.0, 0.0, 0.0
    u = tau * (1.0 - tau)                     # z = 64 u³, u' = 1 − 2τ, u'' = −2
    du = 1.0 - 2.0 * tau
    return 64.0 * u ** 3, 192.0 * u * u * du, 64.0 * (6.0 * u * du * du - 6.0 * u * u)


@dataclass(frozen=True)
class SoleMotion:
    """A sole's pose (x, y, z, yaw) and its first and second time derivatives."""

    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(frozen=True)
class SwingTrajectory:
    """The sole's motion over one :class:`footsteps.Swing`, ``clearance_m`` high."""

    swing: Swing
    clearance_m: float = CLEARANCE_M

    def __post_init__(self) -> None:
        if not (math.isfinite(self.clearance_m) and self.clearance_m >= 0.0
                and self.swing.touchdown_s > self.swing.lift_off_s):
            raise InvalidInputError(f'a swing needs a clearance >= 0 and a flight time > 0: '
                                    f'{self.clearance_m} m, {self.swing}')

    def sample(self, t_s: float) -> SoleMotion:
        """The sole's :class:`SoleMotion` at ``t_s``."""
        lift, land = self.swing.lift, self.swing.land
        flight = self.swing.touchdown_s - self.swing.lift_off_s
        tau = (t_s - self.swing.lift_off_s) / flight
        s, ds, dds = smoothstep5(tau)
        h, dh, ddh = lift_profile(tau)
        dyaw = math.remainder(land.yaw_rad - lift.yaw_rad, 2.0 * math.pi)
        delta = np.array([land.x_m - lift.x_m, land.y_m - lift.y_m, 0.0, dyaw])
        start = np.array([lift.x_m, lift.y_m, 0.0, lift.yaw_rad])
        up = np.array([0.0, 0.0, self.clearance_m, 0.0])
        return SoleMotion(start + s * delta + h * up, (ds * delta + dh * up) / flight,
                          (dds * delta + ddh * up) / flight ** 2)
