"""Rigid-body dynamics and computed-torque control of the lower body (paper Eq. 39-50).

The manipulator model (Eq. 39; the paper's Ġ is a typo for G)::

    τ = M(q) q̈ + H(q, q̇) + G(q)

is evaluated with Pinocchio: M by CRBA (symmetrised), H = C(q, q̇) q̇ the Coriolis and
centrifugal torques (non-linear effects minus gravity), G by the generalized-gravity
algorithm, τ by RNEA and q̈ by ABA. If ``model.armature`` holds the reflected rotor inertias
η² I_a, all of these include it (Eq. 14), consistently.

Computed torque (Eq. 41-45; the paper's τ̇ in Eq. 41-42 and 45 is the servo command τ̂)::

    u = q̈_d + K_d (q̇_d − q̇) + K_p (q_d − q),    τ = M(q) u + H(q, q̇) + G(q)

On an exact model the closed loop is q̈ = u, so each joint's error obeys its own decoupled
``ë_i + K_di ė_i + K_pi e_i = 0`` (Eq. 46-49; Eq. 47 should read Ë = q̈_d − q̈).

Distributed split (master → slaves). The master sends joint i a feed-forward share and the
slave runs its own servo with a constant nominal (link-side) inertia m_i::

    τ_ff_i = (M u)_i − m_i u_i + H_i + G_i,     slave: τ_i = m_i u_i + τ_ff_i

so that the slave's torque equals the full computed torque exactly whenever the slave's
servo command u_i equals the master's (same set-point, same measured state, same gains).
For a PPD slave in actuator coordinates (θ_a = η q, τ = η τ_a) the servo term
η·I_eff·(η u_i) = η² I_eff u_i, so m_i = η² I_eff = M_nom + η² I_a (link-side inertia of
Eq. 14), and the slave's B_eff θ̇_a term cancels the drive-train friction the rigid-body
model does not contain. The Pinocchio model must then carry ``armature`` = η² I_a so that
(M u)_i contains the rotor term the slave's m_i u_i also contains.

Active subset. ``active`` (indices into :attr:`RigidBodyDynamics.joint_names`) selects the
joints that are controlled: the others contribute their q and q̇ to M, H and G, but are
assumed not to accelerate (u_j = 0) and get a zero torque / zero share.

All arrays are numpy float64 of length ``nv``; SI units (rad, rad/s, rad/s², N·m, kg·m²).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from lower_body_description.robot_model import import_pinocchio
from lower_body_msgs_py.errors import ConfigError, InvalidInputError
from lower_body_msgs_py.joints import PAPER, Robot

ArrayLike = Sequence[float] | np.ndarray


@dataclass(frozen=True, slots=True)
class ModelTerms:
    """The model terms of Eq. 39 at one state: M (n×n, kg·m²), H and G (n, N·m)."""

    mass_matrix: np.ndarray
    coriolis_centrifugal: np.ndarray
    gravity: np.ndarray


class RigidBodyDynamics:
    """Joint-space dynamics of a fixed-base tree of 1-DoF joints (Pinocchio wrapper).

    Every method returns fresh numpy arrays (never views into Pinocchio's workspace).
    Not thread-safe: one instance per thread (it owns one ``pinocchio.Data``).
    """

    def __init__(self, model: Any, data: Any = None):
        pin = import_pinocchio()
        self._pin = pin
        if model.nq != model.nv or any(model.joints[i].nv != 1 for i in range(1, model.njoints)):
            raise ConfigError('pinocchio model', 'joints',
                              'a fixed-base tree of 1-DoF joints (nq == nv, one per joint)',
                              f'nq={model.nq}, nv={model.nv}')
        self.model = model
        self.data = data if data is not None else model.createData()
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self.nv: int = int(model.nv)
        self._zero = np.zeros(self.nv)

    @classmethod
    def from_urdf(cls, path: str | Path | None = None,
                  armature: Mapping[str, float] | None = None,
                  robot: Robot = PAPER) -> RigidBodyDynamics:
        """Load a URDF; ``None`` is ``robot``'s own (``robot_model.build_pinocchio_model``).

        ``armature`` maps joint names to reflected rotor inertias η² I_a [kg·m²].
        :raises ConfigError: the file does not load, a joint name is unknown, bad values.
        """
        if path is None:
            from lower_body_description.robot_model import build_pinocchio_model
            model, data = build_pinocchio_model(None, armature, robot=robot)
            return cls(model, data)
        pin = import_pinocchio()
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError, OSError) as exc:
            raise ConfigError(str(path), 'robot', 'a URDF that Pinocchio can load',
                              str(exc)) from exc
        dyn = cls(model)
        if armature:
            values = np.zeros(dyn.nv)
            for name, value in armature.items():
                if name not in dyn.joint_names:
                    raise ConfigError('armature', name, f'one of {dyn.joint_names}')
                values[dyn.index(name)] = float(value)
            if not np.all(np.isfinite(values)) or np.any(values < 0.0):
                raise ConfigError('armature', 'armature', 'finite non-negative inertias',
                                  dict(armature))
            model.armature = values
        return dyn

    # --- helpers ---------------------------------------------------------------------------

    def index(self, joint: str) -> int:
        """Index of ``joint`` in :attr:`joint_names` (= its velocity index)."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise InvalidInputError(f'unknown joint {joint!r}; known: {self.joint_names}') \
                from None

    def vector(self, x: ArrayLike, name: str) -> np.ndarray:
        """``x`` as a finite float64 vector of length nv, or :class:`InvalidInputError`."""
        arr = np.asarray(x, dtype=float)
        if arr.shape != (self.nv,):
            raise InvalidInputError(f'{name}: expected shape ({self.nv},), got {arr.shape}')
        if not np.isfinite(arr).all():
            raise InvalidInputError(f'{name}: non-finite entries {arr}')
        return arr

    # --- Eq. 39 terms ----------------------------------------------------------------------

    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        """M(q) [kg·m²], symmetric positive definite (CRBA, incl. armature)."""
        upper = self._pin.crba(self.model, self.data, self.vector(q, 'q'))
        return np.triu(upper) + np.triu(upper, 1).T

    def coriolis_centrifugal(self, q: ArrayLike, v: ArrayLike) -> np.ndarray:
        """H(q, q̇) = C(q, q̇) q̇ [N·m]: non-linear effects minus gravity."""
        q = self.vector(q, 'q')
        nle = self._pin.nonLinearEffects(self.model, self.data, q, self.vector(v, 'v')).copy()
        return nle - self._pin.computeGeneralizedGravity(self.model, self.data, q)

    def gravity(self, q: ArrayLike) -> np.ndarray:
        """G(q) [N·m], the generalized gravity torques."""
        return self._pin.computeGeneralizedGravity(self.model, self.data,
                                                   self.vector(q, 'q')).copy()

    def gravity_derivative(self, q: ArrayLike) -> np.ndarray:
        """∂G/∂q (n×n) [N·m/rad] at ``q``."""
        return np.array(self._pin.computeGeneralizedGravityDerivatives(
            self.model, self.data, self.vector(q, 'q')), dtype=float)

    def nonlinear_effects(self, q: ArrayLike, v: ArrayLike) -> np.ndarray:
        """H(q, q̇) + G(q) [N·m] in one pass."""
        return self._pin.nonLinearEffects(self.model, self.data, self.vector(q, 'q'),
                                          self.vector(v, 'v')).copy()

    def terms(self, q: ArrayLike, v: ArrayLike) -> ModelTerms:
        """M, H and G at (q, q̇) (Eq. 39)."""
        return ModelTerms(self.mass_matrix(q), self.coriolis_centrifugal(q, v), self.gravity(q))

    def inverse_dynamics(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> np.ndarray:
        """τ = M(q) q̈ + H(q, q̇) + G(q) [N·m] (RNEA, Eq. 39)."""
        return self._pin.rnea(self.model, self.data, self.vector(q, 'q'), self.vector(v, 'v'),
                              self.vector(a, 'a')).copy()

    def forward_dynamics(self, q: ArrayLike, v: ArrayLike, tau: ArrayLike) -> np.ndarray:
        """q̈ = M(q)⁻¹ (τ − H − G) [rad/s²] (ABA)."""
        return self._pin.aba(self.model, self.data, self.vector(q, 'q'), self.vector(v, 'v'),
                             self.vector(tau, 'tau')).copy()


# --- computed-torque control (Eq. 41-50) ---------------------------------------------------


def _active_mask(dyn: RigidBodyDynamics, active: ArrayLike | None) -> np.ndarray | None:
    if active is None:
        return None
    idx = np.asarray(active, dtype=int).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= dyn.nv):
        raise InvalidInputError(f'active: indices must be in [0, {dyn.nv}), got {idx}')
    mask = np.zeros(dyn.nv, dtype=bool)
    mask[idx] = True
    return mask


def servo_command(dyn: RigidBodyDynamics, q: ArrayLike, v: ArrayLike, q_d: ArrayLike,
                  v_d: ArrayLike, a_d: ArrayLike, kp: ArrayLike, kd: ArrayLike,
                  active: ArrayLike | None = None) -> np.ndarray:
    """u = q̈_d + K_d (q̇_d − q̇) + K_p (q_d − q) [rad/s²] (Eq. 43-45), diagonal gains.

    ``kp`` [1/s²] and ``kd`` [1/s] are per-joint vectors. Inactive joints get u = 0.
    """
    u = (dyn.vector(a_d, 'a_d') + dyn.vector(kd, 'kd') * (dyn.vector(v_d, 'v_d')
                                                         - dyn.vector(v, 'v'))
         + dyn.vector(kp, 'kp') * (dyn.vector(q_d, 'q_d') - dyn.vector(q, 'q')))
    mask = _active_mask(dyn, active)
    if mask is not None:
        u[~mask] = 0.0
    return u


def computed_torque(dyn: RigidBodyDynamics, q: ArrayLike, v: ArrayLike, q_d: ArrayLike,
                    v_d: ArrayLike, a_d: ArrayLike, kp: ArrayLike, kd: ArrayLike,
                    active: ArrayLike | None = None) -> np.ndarray:
    """τ = M(q) u + H(q, q̇) + G(q) [N·m] (Eq. 41-45), with u of :func:`servo_command`.

    Evaluated as one RNEA pass, ``rnea(q, q̇, u)``, which is exactly M u + H + G.
    Inactive joints (not in ``active``) get τ = 0.
    """
    u = servo_command(dyn, q, v, q_d, v_d, a_d, kp, kd, active)
    tau = dyn.inverse_dynamics(q, v, u)
    mask = _active_mask(dyn, active)
    if mask is not None:
        tau[~mask] = 0.0
    return tau


def feedforward_shares(dyn: RigidBodyDynamics, q: ArrayLike, v: ArrayLike, q_d: ArrayLike,
                       v_d: ArrayLike, a_d: ArrayLike, kp: ArrayLike, kd: ArrayLike,
                       nominal_inertia: ArrayLike,
                       active: ArrayLike | None = None) -> np.ndarray:
    """Each joint's feed-forward share τ_ff_i = (M u)_i − m_i u_i + H_i + G_i [N·m].

    ``nominal_inertia`` m [kg·m²] is the constant link-side inertia each slave's servo uses
    (η² I_eff for a PPD slave). ``m ∘ u + τ_ff`` equals :func:`computed_torque` exactly.
    Inactive joints get a zero share.
    """
    m = dyn.vector(nominal_inertia, 'nominal_inertia')
    u = servo_command(dyn, q, v, q_d, v_d, a_d, kp, kd, active)
    share = dyn.inverse_dynamics(q, v, u) - m * u
    mask = _active_mask(dyn, active)
    if mask is not None:
        share[~mask] = 0.0
    return share


def coupling_disturbances(dyn: RigidBodyDynamics, q: ArrayLike, v: ArrayLike,
                          a: ArrayLike) -> np.ndarray:
    """d of Eq. 17 for every joint: d_i = τ_i − M_ii q̈_i [N·m], τ = RNEA(q, q̇, q̈).

    That is Σ_{j≠i} M_ij q̈_j + H_i + G_i: what an independent-joint (PPD) servo sees as a
    disturbance (it reaches the motor as d/η, Eq. 19). Viscous friction is not in the
    rigid-body model and so not in d.
    """
    a = dyn.vector(a, 'a')
    tau = dyn.inverse_dynamics(q, v, a)
    return tau - np.diag(dyn.mass_matrix(q)) * a


def coupling_disturbance(dyn: RigidBodyDynamics, q: ArrayLike, v: ArrayLike, a: ArrayLike,
                         joint_index: int) -> float:
    """d of Eq. 17 for joint ``joint_index``: τ_i − M_ii q̈_i [N·m]."""
    if not 0 <= joint_index < dyn.nv:
        raise InvalidInputError(f'joint_index must be in [0, {dyn.nv}), got {joint_index}')
    return float(coupling_disturbances(dyn, q, v, a)[joint_index])
