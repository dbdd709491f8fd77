"""What the foot wrenches tell the walking controller: the measured ZMP, a ZMP / CoM
feedback term, and touchdown and lift-off with hysteresis.

**Centre of pressure of one foot.** The sim's (and a six-axis sensor's) wrench is the
ground's force f and moment τ on the foot, in the sole frame, about the sole centre. On a
flat sole the pressure's resultant acts in the sole plane z = 0 at p where the moment
vanishes: τ = p × f + (0, 0, τ_n), so p = (−τ_y / f_z, τ_x / f_z, 0).

**ZMP of both feet.** Each foot's CoP taken to the world, averaged with the feet's vertical
forces as weights: p = Σ f_z,i p_i / Σ f_z,i (Kajita, Hirukawa, Harada, Yokoi, *Introduction
to Humanoid Robotics*, Springer 2014, Sect. 3.3). For level soles on one plane this is
exactly the ZMP of the summed wrench. A foot below ``min_force_n`` does not count.

**ZMP / CoM feedback.** A correction of the CoM velocity command, in the form of the
CoM-ZMP regulator of Choi, Kim, Oh, You, "Posture/walking control for humanoid robot based
on kinematic resolution of CoM Jacobian with embedded motion", IEEE Trans. Robotics 23(6),
2007::

    Δẋ = k_zmp (p_measured − p_ref) − k_com (x − x_ref)

Under the linear inverted pendulum (p = x − ẍ/ω², ω² = g/z_c) with the corrected velocity
tracked, the CoM error e = x − x_ref obeys (k_zmp/ω²) ë + ė + (k_com − k_zmp) e = 0: it
decays if and only if k_com > k_zmp > 0.

**Touchdown.** A foot is in contact once its vertical force exceeds ``on_n`` and out of
contact once it falls below ``off_n`` < ``on_n``: the hysteresis keeps the contact
solver's chatter about one threshold from toggling it. The touchdown instants are what the
CPG's phase reset needs.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from lower_body_msgs_py.errors import InvalidInputError

#: Below this vertical force [N] a foot's CoP is not defined (it carries no weight).
MIN_FORCE_N = 5.0


def sole_cop(force: np.ndarray, torque: np.ndarray,
             min_force_n: float = MIN_FORCE_N) -> np.ndarray | None:
    """The centre of pressure (x, y) [m] in the sole frame, or None below ``min_force_n``."""
    f_z = float(force[2])
    if f_z < min_force_n:
        return None
    return np.array([-float(torque[1]) / f_z, float(torque[0]) / f_z])


def measured_zmp(soles: Mapping[str, Any],
                 wrenches: Mapping[str, tuple[np.ndarray, np.ndarray]],
                 min_force_n: float = MIN_FORCE_N) -> np.ndarray | None:
    """The ZMP (x, y, z) [m] in the world from each foot's sole pose (SE3 in the world) and
    its wrench (force, torque in the sole frame about its centre), or None if no foot
    carries ``min_force_n``."""
    total, weighted = 0.0, np.zeros(3)
    for side, (force, torque) in wrenches.items():
        cop = sole_cop(force, torque, min_force_n)
        if cop is None:
            continue
        pose = soles[side]
        f_z = float((pose.rotation @ np.asarray(force, float))[2])
        weighted += f_z * pose.act(np.array([cop[0], cop[1], 0.0]))
        total += f_z
    return weighted / total if total > 0.0 else None


@dataclass(frozen=True)
class ZmpFeedback:
    """The CoM velocity correction Δẋ = k_zmp (p − p_ref) − k_com (x − x_ref) [1/s]."""

    k_zmp: float
    k_com: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.k_zmp) and math.isfinite(self.k_com)
                and self.k_com > self.k_zmp > 0.0):
            raise InvalidInputError(f'the CoM-ZMP feedback is stable only for k_com > k_zmp '
                                    f'> 0, got k_zmp={self.k_zmp}, k_com={self.k_com}')

    def velocity_correction(self, zmp_m: np.ndarray, zmp_ref_m: np.ndarray, com_m: np.ndarray,
                            com_ref_m: np.ndarray) -> np.ndarray:
        """Δẋ [m/s] to add to the planned CoM velocity (horizontal axes)."""
        return self.k_zmp * (np.asarray(zmp_m, float) - zmp_ref_m) \
            - self.k_com * (np.asarray(com_m, float) - com_ref_m)


@dataclass
class TouchdownDetector:
    """Contact of one foot from its vertical force, with hysteresis: touchdown above
    ``on_n``, lift-off below ``off_n`` [N]. ``events`` lists (time, 'touchdown' or
    'liftoff')."""

    on_n: float = 50.0
    off_n: float = 15.0
    in_contact: bool = False
    events: list[tuple[float, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.on_n) and math.isfinite(self.off_n)
                and self.on_n > self.off_n >= 0.0):
            raise InvalidInputError(f'touchdown needs on_n > off_n >= 0, got {self.on_n}, '
                                    f'{self.off_n}')

    def update(self, t_s: float, force_z_n: float) -> str | None:
        """Feed one reading; returns 'touchdown' or 'liftoff' when the contact changes."""
        if not self.in_contact and force_z_n > self.on_n:
            self.in_contact = True
            self.events.append((t_s, 'touchdown'))
            return 'touchdown'
        if self.in_contact and force_z_n < self.off_n:
            self.in_contact = False
            self.events.append((t_s, 'liftoff'))
            return 'liftoff'
        return None

    @property
    def touchdowns_s(self) -> list[float]:
        return [t for t, kind in self.events if kind == 'touchdown']


def stance_com(ik, q_all: np.ndarray, pelvis_rotation: np.ndarray, side: str,
               sole_world: Any) -> np.ndarray:
    """The whole robot's CoM [m] in the world estimated from the stance leg: the ``side``
    sole flat where it was put (``sole_world``, SE3), the joints' encoders ``q_all`` and the
    pelvis's orientation from the IMU (no ground truth): the pelvis sits where the leg's
    kinematics hold it above that sole."""
    sole_in_pelvis = ik.sole_in_pelvis(side, q_all)
    position = np.asarray(sole_world.translation, float) \
        - pelvis_rotation @ np.asarray(sole_in_pelvis.translation, float)
    return position + pelvis_rotation @ ik.com_in_pelvis(q_all)


@dataclass
class ComOffset:
    """The CoM correction of :class:`ZmpFeedback` integrated at the task rate: the offset
    [m] (horizontal axes) added to the pattern's CoM, Δx += Δẋ T, bounded by ``limit_m``."""

    feedback: ZmpFeedback
    dt_s: float
    limit_m: float = 0.03
    offset: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def update(self, zmp_m, zmp_ref_m, com_m, com_ref_m, axes=(0, 1)) -> np.ndarray:
        """Integrate one period (only ``axes``); returns the new offset."""
        rate = self.feedback.velocity_correction(np.asarray(zmp_m, float)[:2], zmp_ref_m[:2],
                                                 np.asarray(com_m, float)[:2], com_ref_m[:2])
        for a in axes:
            self.offset[a] = float(np.clip(self.offset[a] + rate[a] * self.dt_s,
                                           -self.limit_m, self.limit_m))
        return self.offset
