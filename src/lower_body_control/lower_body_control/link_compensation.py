"""Set-point correction for elastic joints: the motor reference that puts the link, not the
motor, on the desired posture (docs/flexible-links.md, "Sag compensation").

With the encoder on the motor side the servo puts θ_m on its reference, and a joint spring
of stiffness k lets the link hang off it by τ_s/k, which at rest is the gravity torque g(q)
that holds the link. The standard set-point correction for robots with elastic joints
(Spong 1987; De Luca, Siciliano & Zollo, Automatica 2005) raises the motor reference by
that deflection, evaluated on the desired posture:

    θ_d = q_d + K⁻¹ g(q_d)
    θ̇_d = q̇_d + K⁻¹ G′(q_d) q̇_d                                       (G′ = ∂g/∂q)
    θ̈_d = q̈_d + K⁻¹ (G′(q_d) q̈_d + [d/dε G′(q_d + ε q̇_d)]_0 q̇_d)

The rates are the offset's derivatives, so that the slaves, which extrapolate a set-point
with its rates, see one smooth reference; the curvature term of θ̈_d is a central difference
of G′ along q̇_d (:data:`CURVATURE_STEP_S`). The link's inertial deflection
K⁻¹ (M q̈ + C q̇) is not corrected: in the paper's slow motion it is at most 8e-5 rad (the
ankle's), against a sag of up to 1.4e-3 rad.

K is diagonal, k_i from the same function the flexible sim builds its springs with
(:func:`lower_body_control.gain_design.link_stiffness`); g from the master's Pinocchio model.
The joints that are not driven enter g with the posture given (the measured one).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from lower_body_control.gain_design import link_stiffness
from lower_body_description.actuators import ActuatorParams, load_actuators
from lower_body_msgs_py.joints import ALL_JOINTS

#: The master's ``link_compensation`` choices: ``none`` (the motor reference is q_d, the
#: paper's setting) or ``sag`` (θ_d = q_d + K⁻¹ g(q_d)).
LINK_COMPENSATIONS = ('none', 'sag')
#: ε [s] of the curvature term's central difference, G′(q_d ± ε q̇_d): a step of at most
#: 1e-3 rad in the paper's motion, truncation and rounding both far below 1e-9 relative.
CURVATURE_STEP_S = 1e-3


class SagCompensation:
    """θ_d − q_d and its rates for the driven ``joints`` (``dynamics``: a
    :class:`~lower_body_control.dynamics.RigidBodyDynamics` over :data:`ALL_JOINTS`)."""

    def __init__(self, joints: Sequence[str], dynamics,
                 actuators: Mapping[str, ActuatorParams] | None = None):
        recs = actuators or load_actuators(joints=list(joints))
        self.joints = tuple(joints)
        self.index = np.array([ALL_JOINTS.index(j) for j in self.joints])
        self.stiffness_nm_rad = np.array([link_stiffness(recs[j]) for j in self.joints])
        self.dynamics = dynamics

    def offsets(self, q_all: np.ndarray, q_d: np.ndarray, v_d: np.ndarray,
                a_d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(θ_d − q_d, θ̇_d − q̇_d, θ̈_d − q̈_d) of the driven joints for the desired motion
        (q_d, q̇_d, q̈_d) of the driven joints; the other joints at ``q_all`` (every joint)."""
        q = np.array(q_all, dtype=float)
        q[self.index] = q_d
        k, idx = self.stiffness_nm_rad, self.index
        v_d, a_d = np.asarray(v_d, float), np.asarray(a_d, float)
        sag = self.dynamics.gravity(q)[idx] / k
        slope = self._slope(q)
        step = np.zeros_like(q)
        step[idx] = CURVATURE_STEP_S * v_d
        curvature = (self._slope(q + step) - self._slope(q - step)) @ v_d \
            / (2.0 * CURVATURE_STEP_S)
        return sag, slope @ v_d / k, (slope @ a_d + curvature) / k

    def _slope(self, q: np.ndarray) -> np.ndarray:
        """∂g/∂q among the driven joints at ``q`` (every joint)."""
        return self.dynamics.gravity_derivative(q)[np.ix_(self.index, self.index)]
