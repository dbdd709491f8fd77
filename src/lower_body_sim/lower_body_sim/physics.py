"""The pybullet "hardware" of the lower body: actuator torques in, joint state out (no rclpy).

Drive train (paper Eq. 14) — "armature by torque shaping"
--------------------------------------------------------
A geared joint's actuator adds the reflected rotor inertia η² I_a and the damping
B + η² B_a to the link dynamics:

    (M(q) + A) q̈ + D q̇ + b(q, q̇) = τ_cmd,   A = diag(η² I_a),  D = diag(B + η² B_a),

with b the Coriolis, centrifugal and gravity terms. pybullet has no armature field (bullet3
issue #2249), so each step this module

1. reads q, q̇ and evaluates M(q) and b(q, q̇) = ID(q, q̇, 0) of the same URDF with
   Pinocchio (CRBA and RNEA, several times faster than pybullet's own
   ``calculateMassMatrix`` / ``calculateInverseDynamics``, which agree with them to
   rounding error);
2. solves the accelerations the real drive train would give,
   q̈ = (M + A)⁻¹ (τ_cmd − D q̇ − b);
3. applies τ_applied = M q̈ + b, so that pybullet's forward dynamics, M q̈ + b = τ_applied,
   produce exactly that q̈ and its semi-implicit Euler integrator advances the state with it.

Steps 1-2 are affine in the command, τ_applied = K τ_cmd + c with K = M (M + A)⁻¹ and
c = b − K (D q̇ + b): :meth:`PybulletLowerBody.prepare` evaluates K and c from the state
alone, so the sim node does it while the commands of the next step are on their way.

For the fixed base this is exact: it equals Pinocchio with ``model.armature = η² I_a`` and the
damping torque −D q̇ (tested in ``test/test_description_fidelity.py`` and
``test_physics.py``). ``rotor_model=False`` applies τ_cmd unchanged (bare links, no drive
train), for comparison. A joint held by :meth:`PybulletLowerBody.hold_passive` is taken out
of the shaping (its row and column): the others then see the exact dynamics as long as the
held joints stay still, which their position motors ensure up to their compliance.

Every |τ_cmd| is first clamped to the actuator's peak link torque η K_T i_max (the hardware's
own limit); :class:`StepResult` says which joints were clamped.

Times in s, angles in rad, torques at the link in N·m. Arrays are in the order of
the robot's joints (``joint_names``: ``robot.all_joints``, the paper's ten by default).
"""
from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from lower_body_description.actuators import ActuatorParams
from lower_body_msgs_py.errors import ConfigError, InvalidInputError, LowerBodyError
from lower_body_msgs_py.joints import PAPER, Robot
from lower_body_runtime import acceleration
from lower_body_sim.body_cache import make_body_cache
from lower_body_sim.push import PushSchedule

try:  # the per-step small-matrix arithmetic in C (_shaping.c), built by setup.py
    from lower_body_sim import _shaping
except ImportError:  # not built (no compiler): numpy, the reference
    _shaping = None

#: The most driven joints ``_shaping.terms`` takes (its MAX_N); more go through numpy.
_C_MAX_DRIVEN = 32


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (pybullet prints its banner and URDF merge log there)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        with contextlib.suppress(Exception):
            ctypes.CDLL(None).fflush(None)  # C stdio buffers, before fd 1 is restored
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _pybullet() -> Any:
    try:
        with _quiet_stdout():
            import pybullet
    except ImportError as exc:
        raise ConfigError('python environment', 'pybullet', 'the pybullet package',
                          str(exc)) from exc
    return pybullet


class PhysicsError(LowerBodyError):
    """pybullet could not start or load the robot."""


@dataclass(frozen=True, slots=True)
class StepResult:
    """What the actuators did during one step (arrays in ``joint_names`` order).

    ``applied_nm`` is the link torque each actuator produced: the command clamped to the peak
    torque (0 for joints held passive). ``clamped`` is True where the command was limited.
    """

    applied_nm: np.ndarray
    clamped: np.ndarray


class PybulletLowerBody:
    """The fixed-base lower body in its own pybullet client (see the module docstring).

    ``actuators`` must hold a record for every joint of ``robot`` (default the paper's ten;
    ``urdf_path`` must be that robot's).
    ``initial_positions`` (rad, by joint name; others 0) is the state after construction.
    """

    links = 'rigid'  # the sim's ``links`` parameter; FlexibleLowerBody is 'flexible'

    def __init__(self, urdf_path: str | Path, actuators: Mapping[str, ActuatorParams], *,
                 dt_s: float = 1e-3, gravity_m_s2: float = 9.81, gui: bool = False,
                 rotor_model: bool = True,
                 initial_positions: Mapping[str, float] | None = None,
                 robot: Robot = PAPER) -> None:
        self.robot = robot
        self.joint_names: tuple[str, ...] = robot.all_joints
        missing = [j for j in self.joint_names if j not in actuators]
        if missing:
            raise ConfigError('actuators', f'actuators.{missing[0]}', 'a record for every joint')
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError('PybulletLowerBody', 'dt_s', 'a positive time step (s)', dt_s)
        self._p = _pybullet()
        self.dt_s = float(dt_s)
        self.rotor_model = bool(rotor_model)
        records = [actuators[j] for j in self.joint_names]
        self.peak_torque_nm = np.array([a.peak_torque_nm for a in records])
        self._neg_peak_nm = -self.peak_torque_nm  # for step(): clamping without np.clip
        self.reflected_inertia_kg_m2 = np.array([a.reflected_inertia_kg_m2 for a in records])
        self.damping_nm_s_rad = np.array([a.reflected_damping_nm_s_rad for a in records])
        self._client = -1
        # What was read since the last step and the shaping prepared for the next: one
        # owner, which the nominal step in C fills too (body_cache.py); a new one whenever
        # the driven joints change (_driven_changed).
        self.cache = make_body_cache(len(self.joint_names), np.arange(len(self.joint_names)))
        self._connect(gui)
        try:
            self._load(Path(urdf_path), gravity_m_s2)
        except BaseException:
            self.close()
            raise
        self._driven = np.ones(len(self.joint_names), dtype=bool)
        self._zeros = np.zeros(len(self.joint_names))
        self._c = _shaping if acceleration.compiled() else None
        self._driven_changed()
        if self.rotor_model:
            self._load_dynamics(Path(urdf_path), gravity_m_s2)
        self.reset(dict(initial_positions or {}))

    # --- set-up ---------------------------------------------------------------------------

    def _connect(self, gui: bool) -> None:
        p = self._p
        self._client = p.connect(p.GUI if gui else p.DIRECT)
        if self._client < 0:
            raise PhysicsError('pybullet could not connect (GUI without a display?)')

    def _load(self, urdf: Path, gravity_m_s2: float) -> None:
        p = self._p
        self._load_body(urdf, gravity_m_s2, fixed_base=True,
                        flags=p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MERGE_FIXED_LINKS)

    def _load_body(self, urdf: Path, gravity_m_s2: float, fixed_base: bool,
                   flags: int) -> None:
        """The world's settings and the robot, undamped, its motors off."""
        p, cid = self._p, self._client
        if not urdf.is_file():
            raise ConfigError(str(urdf), 'robot', 'an existing URDF file')
        p.setTimeStep(self.dt_s, physicsClientId=cid)
        p.setGravity(0.0, 0.0, -float(gravity_m_s2), physicsClientId=cid)
        p.setRealTimeSimulation(0, physicsClientId=cid)
        try:
            with _quiet_stdout():
                self._body = p.loadURDF(str(urdf), useFixedBase=fixed_base, flags=flags,
                                        physicsClientId=cid)
        except p.error as exc:
            raise ConfigError(str(urdf), 'robot', 'a URDF that pybullet can load',
                              str(exc)) from exc
        self._map_joints(str(urdf))
        for link in range(-1, p.getNumJoints(self._body, physicsClientId=cid)):
            p.changeDynamics(self._body, link, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0, physicsClientId=cid)
        self._motors_off(np.arange(len(self.joint_names)))

    def _load_dynamics(self, urdf: Path, gravity_m_s2: float) -> None:
        """The Pinocchio model of the same URDF, for M(q) and b(q, q̇) in the shaping."""
        from lower_body_description.robot_model import build_pinocchio_model, import_pinocchio

        self._pin = import_pinocchio()
        self._model, self._data = build_pinocchio_model(urdf, robot=self.robot)
        self._model.gravity.linear = np.array([0.0, 0.0, -float(gravity_m_s2)])
        self._data = self._model.createData()

    def _map_joints(self, source: str) -> None:
        p, cid = self._p, self._client
        by_name: dict[str, int] = {}
        movable = []
        for i in range(p.getNumJoints(self._body, physicsClientId=cid)):
            info = p.getJointInfo(self._body, i, physicsClientId=cid)
            if info[2] != p.JOINT_FIXED:
                by_name[info[1].decode()] = i
                movable.append(i)
        if sorted(by_name) != sorted(self.joint_names):
            raise ConfigError(source, 'joints', f'the movable joints {self.joint_names}',
                              sorted(by_name))
        #: pybullet joint index of each of our joints.
        self._index = [by_name[j] for j in self.joint_names]
        # pybullet orders the degrees of freedom of calculateMassMatrix / -InverseDynamics
        # by joint index: _dof[i] is the position of our joint i in that order.
        self._dof = np.array([sorted(movable).index(k) for k in self._index])

    def _motors_off(self, joints: np.ndarray) -> None:
        """Disable pybullet's default velocity motors, so only our torques act."""
        idx = [self._index[i] for i in joints]
        self._p.setJointMotorControlArray(self._body, idx, self._p.VELOCITY_CONTROL,
                                          forces=[0.0] * len(idx),
                                          physicsClientId=self._client)

    # --- state ----------------------------------------------------------------------------

    def _vector(self, values: Mapping[str, float] | np.ndarray | Iterable[float] | None,
                what: str) -> np.ndarray:
        if type(values) is np.ndarray and values.shape == self._zeros.shape \
                and values.dtype == np.float64:  # the loop's case: one copy, one check
            out = values.copy()
            if not np.isfinite(out).all():
                raise InvalidInputError(f'{what} contains a non-finite value')
            return out
        out = np.zeros(len(self.joint_names))
        if values is None:
            return out
        if isinstance(values, Mapping):
            for name, value in values.items():
                out[self.robot.index(name)] = float(value)
        else:
            arr = np.asarray(values, dtype=float)
            if arr.shape != out.shape:
                raise InvalidInputError(f'{what} has shape {arr.shape}, expected {out.shape}')
            out[:] = arr
        if not np.all(np.isfinite(out)):
            raise InvalidInputError(f'{what} contains a non-finite value')
        return out

    def reset(self, positions: Mapping[str, float] | np.ndarray | Iterable[float],
              velocities: Mapping[str, float] | np.ndarray | Iterable[float] | None = None
              ) -> None:
        """Put the robot at ``positions`` (rad) with ``velocities`` (rad/s).

        A mapping names some joints (the others get 0); an array gives all in order.
        """
        q = self._vector(positions, 'positions')
        v = self._vector(velocities, 'velocities')
        self._forget_state()
        for i, k in enumerate(self._index):
            self._p.resetJointState(self._body, k, q[i], v[i], physicsClientId=self._client)

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions (rad) and velocities (rad/s), ``joint_names`` order (copies)."""
        cache = self.cache
        if not cache.fresh:
            states = self._p.getJointStates(self._body, self._index,
                                            physicsClientId=self._client)
            if self._c is not None:
                self._c.readings(states, cache.q, cache.v)
            else:
                cache.q[:] = np.fromiter((s[0] for s in states), float, len(states))
                cache.v[:] = np.fromiter((s[1] for s in states), float, len(states))
            cache.fresh = True
        return cache.q.copy(), cache.v.copy()

    # --- actuation ------------------------------------------------------------------------

    def prepare(self) -> None:
        """Evaluate the shaping's state-dependent part for the current state now.

        τ_applied = M q̈ + b with q̈ = (M + A)⁻¹ (τ − D q̇ − b) is affine in the command:
        τ_applied = K τ + c with K = M (M + A)⁻¹ and c = b − K (D q̇ + b), on the driven
        joints. K and c depend on the state only, so the sim evaluates them while the
        commands of the next step are on their way (CRBA, RNEA and the inverse), and
        :meth:`step` only applies them. :meth:`step` calls this itself if nobody did.
        The algebra runs in C where ``_shaping`` was built (Cholesky of M_dd + A, without
        numpy's dispatch); the numpy lines below are its reference.
        """
        cache = self.cache
        if cache.ready or not (self.rotor_model and self._d_idx.size):
            return
        q, v = self.read()
        pin, model, data, d = self._pin, self._model, self._data, self._d_idx
        m = pin.crba(model, data, q)  # CRBA fills the upper triangle only
        b = pin.rnea(model, data, q, v, self._zeros)
        if self._c is not None and d.size <= _C_MAX_DRIVEN:
            # terms() writes them: Cholesky of M_dd + A
            if self._c.terms(m, b, v, d, self._armature_d, self._damping_d, cache.k, cache.c):
                cache.ready = True
                return
        m_dd = m[self._dd]
        m_dd[self._lower] = m_dd.T[self._lower]
        b_d = b[d]
        k = m_dd @ np.linalg.inv(m_dd + self._armature_dd)
        self._set_terms(k, b_d - k @ (self._damping_d * v[d] + b_d))

    def _set_terms(self, k: np.ndarray, c: np.ndarray) -> None:
        """The shaping terms prepared (into the cache's arrays)."""
        self.cache.k[...] = k
        self.cache.c[...] = c
        self.cache.ready = True

    def _forget_state(self) -> None:
        """The state changed (a step, a reset): the cached reading and shaping are stale."""
        self.cache.forget()

    def _driven_changed(self) -> None:
        """Index arrays of the driven joints, kept for the per-step shaping."""
        self._d_idx = np.flatnonzero(self._driven)
        self.cache.retire()  # the terms of other driven joints: whoever holds it steps in Python
        self.cache = make_body_cache(len(self.joint_names), self._d_idx)
        self._passive_idx = np.flatnonzero(~self._driven)
        self._d_bullet = [self._index[i] for i in self._d_idx]
        self._armature_d = self.reflected_inertia_kg_m2[self._d_idx]
        self._armature_dd = np.diag(self._armature_d)
        self._applied_out = np.empty(self._d_idx.size)  # _shaping.apply
        self._damping_d = self.damping_nm_s_rad[self._d_idx]
        self._dd = np.ix_(self._d_idx, self._d_idx)
        self._lower = np.tril_indices(self._d_idx.size, -1)

    def step(self, torque_link_nm: np.ndarray | Iterable[float]) -> StepResult:
        """Apply the actuators' link torques (N·m, ``joint_names`` order) for one step.

        Commands beyond the peak torque are clamped; entries of joints held passive are
        ignored. Raises :class:`InvalidInputError` on a wrong shape or a non-finite value.
        """
        limited, clamped = self._limit(torque_link_nm)
        if self._d_idx.size:
            if self.rotor_model:
                self.prepare()
                k, c = self.cache.k, self.cache.c
                if self._c is not None:
                    applied = self._applied_out
                    self._c.apply(k, c, limited, self._d_idx, applied)
                else:
                    applied = k @ limited[self._d_idx] + c
            else:
                applied = limited[self._d_idx]
            self._p.setJointMotorControlArray(self._body, self._d_bullet,
                                              self._p.TORQUE_CONTROL,
                                              forces=applied.tolist(),
                                              physicsClientId=self._client)
        self._p.stepSimulation(physicsClientId=self._client)
        self._forget_state()
        return StepResult(limited, clamped)

    def _limit(self, torque_link_nm) -> tuple[np.ndarray, np.ndarray]:
        """(limited, clamped): the commands within ±peak torque, 0 on the joints held
        passive, and which driven joints were clamped; InvalidInputError as _vector."""
        tau = torque_link_nm
        if (self._c is not None and type(tau) is np.ndarray and tau.dtype == np.float64
                and tau.shape == self._zeros.shape):  # the loop's case: one C call
            limited, clamped = np.empty(tau.shape), np.empty(tau.shape, bool)
            if self._c.limit(tau, self._neg_peak_nm, self.peak_torque_nm, self._driven,
                             limited, clamped):
                return limited, clamped
        tau = self._vector(tau, 'torque_link_nm')  # the reference; raises on bad input
        # np.clip's dispatch costs several times this; the same values for finite input (_vector)
        limited = np.minimum(np.maximum(tau, self._neg_peak_nm), self.peak_torque_nm)
        clamped = (limited != tau) & self._driven
        if self._passive_idx.size:
            limited[self._passive_idx] = 0.0
        return limited, clamped

    def step_position_motors(self, joints: Iterable[str], targets, velocities,
                             position_gains, velocity_gains, forces) -> None:
        """One step with pybullet's own POSITION_CONTROL motors on ``joints`` instead of our
        torque control (the peer of ``make bench``); every argument in ``joints`` order."""
        rows = [self.robot.index(j) for j in joints]
        self._p.setJointMotorControlArray(
            self._body, [self._index[i] for i in rows], self._p.POSITION_CONTROL,
            targetPositions=list(map(float, targets)),
            targetVelocities=list(map(float, velocities)),
            positionGains=list(map(float, position_gains)),
            velocityGains=list(map(float, velocity_gains)), forces=list(map(float, forces)),
            physicsClientId=self._client)
        self._p.stepSimulation(physicsClientId=self._client)
        self._forget_state()

    def hold_passive(self, joints: Iterable[str], positions: Mapping[str, float] | None = None,
                     max_force_nm: float | None = None) -> None:
        """Hold ``joints`` (driven by no one) with pybullet position motors.

        ``positions`` (rad) default to the current ones; the motor force is limited to
        ``max_force_nm`` (default: each actuator's peak torque). Their :meth:`step` entries
        are then ignored until :meth:`release`.
        """
        names = [self.robot.check_joint(j) for j in joints]
        if not names:
            return
        q, _ = self.read()
        rows = [self.joint_names.index(j) for j in names]
        targets = [float((positions or {}).get(j, q[i])) for j, i in zip(names, rows, strict=True)]
        forces = ([float(max_force_nm)] * len(rows) if max_force_nm is not None
                  else [float(self.peak_torque_nm[i]) for i in rows])
        if not all(map(math.isfinite, targets + forces)):
            raise InvalidInputError('hold_passive: non-finite position or force')
        self._p.setJointMotorControlArray(self._body, [self._index[i] for i in rows],
                                          self._p.POSITION_CONTROL, targetPositions=targets,
                                          forces=forces, physicsClientId=self._client)
        self._driven[rows] = False
        self._driven_changed()

    def release(self, joints: Iterable[str]) -> None:
        """Hand ``joints`` back to torque control (their position motors off)."""
        rows = np.array([self.robot.index(j) for j in joints], dtype=int)
        if rows.size:
            self._motors_off(rows)
            self._driven[rows] = True
            self._driven_changed()

    @property
    def passive(self) -> tuple[str, ...]:
        """Joints currently held by position motors."""
        return tuple(j for j, on in zip(self.joint_names, self._driven, strict=True) if not on)

    # --- lifetime -------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect this client (idempotent)."""
        if self._client >= 0:
            with contextlib.suppress(Exception):
                self._p.disconnect(physicsClientId=self._client)
            self._client = -1

    def __enter__(self) -> PybulletLowerBody:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()


# --- flexible joints ------------------------------------------------------------------------

#: The sim's ``links`` parameter: rigid (Eq. 14, the default) or flexible (two-mass joints).
LINK_MODELS = ('rigid', 'flexible')


@dataclass(frozen=True, slots=True)
class FlexibleJoint:
    """One joint's two-mass model (link units: angles and torques at the link side).

    motor_inertia_kg_m2 J_m = η² I_a and motor_damping_nm_s_rad η² B_a (the rotor, seen at
    the link); link_damping_nm_s_rad B (the output bearing); omega_res_rad_s the record's
    ω_res (Eq. 36); link_inertia_max_kg_m2 the record's largest M_ii(q) (link side);
    stiffness k = ω_res² M_max; structural_damping c = 2 ζ_s √(k M_max).
    """

    motor_inertia_kg_m2: float
    motor_damping_nm_s_rad: float
    link_damping_nm_s_rad: float
    omega_res_rad_s: float
    link_inertia_max_kg_m2: float
    stiffness_nm_rad: float
    structural_damping_nm_s_rad: float

    @classmethod
    def from_record(cls, record: ActuatorParams, damping_ratio: float) -> FlexibleJoint:
        """k and c from the actuator record: the lowest resonance with the motor side held,
        at the largest link inertia, is the record's ω_res (Eq. 36)."""
        from lower_body_control.gain_design import design_gains, link_stiffness

        omega_res = design_gains(record).omega_res
        m_max = record.link_inertia_max_kg_m2
        k = link_stiffness(record)
        return cls(record.reflected_inertia_kg_m2,
                   record.gear_ratio ** 2 * record.rotor_damping_nm_s_rad,
                   record.link_damping_nm_s_rad, omega_res, m_max, k,
                   2.0 * damping_ratio * math.sqrt(k * m_max))


class FlexibleLowerBody(PybulletLowerBody):
    """The lower body with a torsional spring in every joint (the sim's ``links: flexible``).

    Each joint is two masses: the motor side (the rotor J_m = η² I_a with its damping
    η² B_a, integrated here, semi-implicit Euler) and the link (pybullet, without the rigid
    model's reflected inertia: :meth:`prepare` shapes nothing). They are coupled by
    τ_s = k (θ_m − q) + c (θ̇_m − q̇), which is the link's motor torque (less the bearing
    damping B q̇) and the motor side's load. The command drives the motor side:
    J_m θ̈_m = τ_cmd − η² B_a θ̇_m − τ_s. Both sides see the forces of the state at the start
    of a sub-step, then update velocity and position (symplectic Euler of the coupled
    system); ``substeps`` sub-steps of dt/substeps per :meth:`step`, each one pybullet step.

    θ_m is the motor angle divided by η (link units), so the encoder reads θ_m
    (:meth:`read_motor`); :meth:`read` stays the link (pybullet). A :meth:`reset` pre-loads
    each spring with the gravity torque, so the link starts at rest where it is put.
    ``lock_motors`` (tests) holds the motor sides of some joints where they are.
    """

    links = 'flexible'

    def __init__(self, urdf_path: str | Path, actuators: Mapping[str, ActuatorParams], *,
                 dt_s: float = 1e-3, gravity_m_s2: float = 9.81, gui: bool = False,
                 structural_damping_ratio: float = 0.02, substeps: int = 2,
                 initial_positions: Mapping[str, float] | None = None,
                 robot: Robot = PAPER) -> None:
        if not (math.isfinite(structural_damping_ratio) and structural_damping_ratio >= 0.0):
            raise ConfigError('FlexibleLowerBody', 'structural_damping_ratio',
                              'a finite non-negative damping ratio', structural_damping_ratio)
        if int(substeps) != substeps or substeps < 1:
            raise ConfigError('FlexibleLowerBody', 'substeps', 'a positive integer', substeps)
        missing = [j for j in robot.all_joints if j not in actuators]
        if missing:
            raise ConfigError('actuators', f'actuators.{missing[0]}', 'a record for every joint')
        self.structural_damping_ratio = float(structural_damping_ratio)
        self.substeps = int(substeps)
        self.flex_joints = tuple(FlexibleJoint.from_record(actuators[j], structural_damping_ratio)
                            for j in robot.all_joints)
        self.stiffness_nm_rad = np.array([f.stiffness_nm_rad for f in self.flex_joints])
        self.structural_damping_nm_s_rad = np.array(
            [f.structural_damping_nm_s_rad for f in self.flex_joints])
        flex = self.flex_joints
        self.motor_inertia_kg_m2 = np.array([f.motor_inertia_kg_m2 for f in flex])
        self.motor_damping_nm_s_rad = np.array([f.motor_damping_nm_s_rad for f in flex])
        self.link_damping_nm_s_rad = np.array([f.link_damping_nm_s_rad for f in flex])
        n = len(robot.all_joints)
        self._theta_m, self._omega_m = np.zeros(n), np.zeros(n)
        self._locked = np.zeros(n, dtype=bool)
        super().__init__(urdf_path, actuators, dt_s=dt_s, gravity_m_s2=gravity_m_s2, gui=gui,
                         rotor_model=False, initial_positions=initial_positions, robot=robot)
        self._p.setTimeStep(self.dt_s / self.substeps, physicsClientId=self._client)

    # --- state ----------------------------------------------------------------------------

    def gravity_torque(self, q: np.ndarray | None = None) -> np.ndarray:
        """τ_g(q) (N·m, ``joint_names`` order): the link torques that hold the links still
        at q (default: the current one), from pybullet's inverse dynamics."""
        if q is None:
            q = self.read()[0]
        n = len(self.joint_names)
        qb = np.empty(n)
        qb[self._dof] = q
        tau = self._p.calculateInverseDynamics(self._body, qb.tolist(), [0.0] * n, [0.0] * n,
                                               physicsClientId=self._client)
        return np.asarray(tau)[self._dof]

    def reset(self, positions, velocities=None) -> None:
        """As the rigid :meth:`PybulletLowerBody.reset` for the links; the motor sides at the
        same angles and speeds plus the spring's static deflection τ_g(q)/k."""
        super().reset(positions, velocities)
        q, v = self.read()
        self._theta_m = q + self.gravity_torque(q) / self.stiffness_nm_rad
        self._omega_m = v.copy()

    def reset_motor(self, positions, velocities=None) -> None:
        """Put the motor sides at ``positions`` (link units, rad) and ``velocities``."""
        self._theta_m = self._vector(positions, 'motor positions')
        self._omega_m = self._vector(velocities, 'motor velocities')

    def read_motor(self) -> tuple[np.ndarray, np.ndarray]:
        """Motor-side angles θ_m and speeds θ̇_m in link units (motor angle / η), copies."""
        return self._theta_m.copy(), self._omega_m.copy()

    @property
    def spring_nm(self) -> np.ndarray:
        """τ_s = k (θ_m − q) + c (θ̇_m − q̇) of the state now, per joint (0 on the joints
        nobody drives): what the sim publishes as the link side's effort, of the same state
        as its angles, so that θ_m − q = (τ_s − c (θ̇_m − q̇)) / k follows from what it
        publishes."""
        q, v = self.read()
        out = np.zeros(len(self.joint_names))
        d = self._d_idx
        out[d] = (self.stiffness_nm_rad[d] * (self._theta_m[d] - q[d])
                  + self.structural_damping_nm_s_rad[d] * (self._omega_m[d] - v[d]))
        return out

    def lock_motors(self, joints: Iterable[str], locked: bool = True) -> None:
        """Hold (or free) the motor sides of ``joints`` where they are (a test's clamp)."""
        for j in joints:
            i = self.robot.index(j)
            self._locked[i] = locked
            if locked:
                self._omega_m[i] = 0.0

    def lowest_resonance_rad_s(self, q: np.ndarray | None = None) -> np.ndarray:
        """√(k / M_ii(q)) per joint: each link's resonance with its motor side held and
        the other joints still (M from pybullet at q, default the current one)."""
        return np.sqrt(self.stiffness_nm_rad / self.link_inertia(q))

    def link_inertia(self, q: np.ndarray | None = None) -> np.ndarray:
        """M_ii(q) per joint (kg·m², link side, no rotor)."""
        if q is None:
            q = self.read()[0]
        qb = np.empty(len(self.joint_names))
        qb[self._dof] = q
        m = np.asarray(self._p.calculateMassMatrix(self._body, qb.tolist(),
                                                   physicsClientId=self._client))
        return np.diag(m)[self._dof]

    def omega_dt(self, q: np.ndarray | None = None) -> float:
        """The largest ω h of the driven joints' coupled two-mass modes at q (h the
        sub-step), ω² = k (1/J_m + 1/M_ii): symplectic Euler is stable below 2 and its
        frequency error is about (ω h)²/24."""
        if not self._d_idx.size:
            return 0.0
        m = self.link_inertia(q)[self._d_idx]
        k = self.stiffness_nm_rad[self._d_idx]
        w = np.sqrt(k * (1.0 / self.motor_inertia_kg_m2[self._d_idx] + 1.0 / m))
        return float(w.max() * self.dt_s / self.substeps)

    # --- actuation ------------------------------------------------------------------------

    def step(self, torque_link_nm: np.ndarray | Iterable[float]) -> StepResult:
        """One step of dt: the commands (clamped to the peak torque, 0 on passive joints)
        drive the motor sides; the springs drive the links (see the class docstring)."""
        limited, clamped = self._limit(torque_link_nm)
        p, cid, d = self._p, self._client, self._d_idx
        h = self.dt_s / self.substeps
        unlocked = ~self._locked[d]
        free = d[unlocked]
        for _ in range(self.substeps):
            q, v = self.read()
            if d.size:
                spring = (self.stiffness_nm_rad[d] * (self._theta_m[d] - q[d])
                          + self.structural_damping_nm_s_rad[d] * (self._omega_m[d] - v[d]))
                link = spring - self.link_damping_nm_s_rad[d] * v[d]
                p.setJointMotorControlArray(self._body, self._d_bullet, p.TORQUE_CONTROL,
                                            forces=link.tolist(), physicsClientId=cid)
                if free.size:
                    acc = ((limited[free] - self.motor_damping_nm_s_rad[free] * self._omega_m[free]
                            - spring[unlocked]) / self.motor_inertia_kg_m2[free])
                    self._omega_m[free] += h * acc
                    self._theta_m[free] += h * self._omega_m[free]
            p.stepSimulation(physicsClientId=cid)
            self._forget_state()
        if self._passive_idx.size:  # held by position motors: the motor side is the link
            q, v = self.read()
            self._theta_m[self._passive_idx] = q[self._passive_idx]
            self._omega_m[self._passive_idx] = v[self._passive_idx]
        return StepResult(limited, clamped)

    #: pybullet's position gain of the hold (its default 0.1 corrects a tenth of the position
    #: error per step: soft enough that a ringing neighbour moves a held joint, which raises
    #: and damps the ringing; 1 holds it within the step).
    hold_position_gain = 1.0

    def hold_passive(self, joints: Iterable[str], positions: Mapping[str, float] | None = None,
                     max_force_nm: float | None = None) -> None:
        """As :meth:`PybulletLowerBody.hold_passive`, with the stiff position gain
        :attr:`hold_position_gain`; the motor sides of the held joints follow their links."""
        names = [self.robot.check_joint(j) for j in joints]
        super().hold_passive(names, positions, max_force_nm)
        if not names:
            return
        q, _ = self.read()
        rows = [self.joint_names.index(j) for j in names]
        targets = [float((positions or {}).get(j, q[i])) for j, i in zip(names, rows, strict=True)]
        forces = ([float(max_force_nm)] * len(rows) if max_force_nm is not None
                  else [float(self.peak_torque_nm[i]) for i in rows])
        self._p.setJointMotorControlArray(
            self._body, [self._index[i] for i in rows], self._p.POSITION_CONTROL,
            targetPositions=targets, targetVelocities=[0.0] * len(rows), forces=forces,
            positionGains=[self.hold_position_gain] * len(rows),
            velocityGains=[1.0] * len(rows), physicsClientId=self._client)

    def step_position_motors(self, *args, **kwargs) -> None:
        raise NotImplementedError('flexible links: position motors would bypass the springs')

    def release(self, joints: Iterable[str]) -> None:
        """As :meth:`PybulletLowerBody.release`; the motor sides start where the links are
        (the spring pre-loaded with gravity)."""
        names = [self.robot.check_joint(j) for j in joints]
        super().release(names)
        q, v = self.read()
        g = self.gravity_torque(q)
        for j in names:
            i = self.joint_names.index(j)
            self._theta_m[i] = q[i] + g[i] / self.stiffness_nm_rad[i]
            self._omega_m[i] = v[i]


def make_physics(urdf_path: str | Path, actuators: Mapping[str, ActuatorParams], *,
                 links: str = 'rigid', structural_damping_ratio: float = 0.02,
                 substeps: int = 2, base: str = 'fixed', friction: float = 0.8,
                 **kwargs) -> PybulletLowerBody:
    """The rigid :class:`PybulletLowerBody` or the :class:`FlexibleLowerBody` (``links``) on
    the fixed base; :class:`GroundLowerBody` (rigid links only) for the other ``base``."""
    if base != 'fixed':
        if base not in BASE_MODES:
            raise ConfigError('physics', 'base', f'one of {BASE_MODES}', base)
        if links != 'rigid':
            raise ConfigError('physics', 'links', f"'rigid' with base: {base}", links)
        return GroundLowerBody(urdf_path, actuators, base=base, friction=friction, **kwargs)
    if links == 'rigid':
        return PybulletLowerBody(urdf_path, actuators, **kwargs)
    if links == 'flexible':
        kwargs.pop('rotor_model', None)  # the rotor is the motor side
        return FlexibleLowerBody(urdf_path, actuators,
                                 structural_damping_ratio=structural_damping_ratio,
                                 substeps=substeps, **kwargs)
    raise ConfigError('physics', 'links', f'one of {LINK_MODELS}', links)


# --- the base on the ground ---------------------------------------------------------------

#: The sim's ``base`` parameter (docs/walking.md): the pelvis bolted in the air (the default,
#: :class:`PybulletLowerBody`), on a planarizer (x, z, pitch free) or free (6 DoF).
BASE_MODES = ('fixed', 'planarized', 'floating')


def _cross(a, b) -> np.ndarray:
    """a × b of two 3-vectors (np.cross's dispatch costs several times this)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _rotation(quaternion_xyzw) -> np.ndarray:
    """The 3×3 rotation matrix of a quaternion (x, y, z, w)."""
    x, y, z, w = quaternion_xyzw
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True, slots=True)
class BaseState:
    """The pelvis frame's origin (the URDF's pelvis link frame: the midpoint between the hip
    mounts, 0.05 m above them) in the world: position (m), orientation quaternion
    (x, y, z, w) rotating pelvis-frame vectors into the world, the origin's linear velocity
    and the angular velocity, both in world coordinates."""

    position: np.ndarray
    orientation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        return _rotation(self.orientation)


@dataclass(frozen=True, slots=True)
class ImuReading:
    """A perfect pelvis IMU at the pelvis frame's origin: the orientation (world from pelvis,
    x, y, z, w), the angular velocity in the pelvis frame (rad/s) and the specific force
    f = Rᵀ (a − g) in the pelvis frame (m/s²): what an accelerometer measures, (0, 0, +g)
    at rest and level."""

    orientation: np.ndarray
    angular_velocity: np.ndarray
    specific_force: np.ndarray


@dataclass(frozen=True, slots=True)
class FootWrench:
    """The ground's force and moment on one foot (every contact point's normal and friction
    force summed), about the sole's centre, in the foot link's axes (N, N·m): the sole
    frame. ``contacts`` is the number of contact points."""

    force: np.ndarray
    torque: np.ndarray
    contacts: int


class GroundLowerBody(PybulletLowerBody):
    """The lower body standing on a ground plane (the sim's ``base: planarized | floating``).

    - ``floating``: the URDF with a free base (6 DoF). ``planarized``: the generated variant
      (:func:`lower_body_description.base.planarized_urdf`) on a fixed base, the pelvis
      carried by a prismatic x, a prismatic z and a revolute pitch joint (a planarizer).
    - A static ground plane z = 0 (pybullet's ``GEOM_PLANE``) with lateral friction
      ``friction`` (μ); the feet's own coefficient is set to 1, and Bullet multiplies the
      two, so μ is the contact's. The soles are the feet's collision boxes
      (:func:`lower_body_description.base.sole`).
    - :meth:`reset` puts the pelvis level at x = y = 0 at the height where the lowest sole
      corner just touches z = 0 (:attr:`standing_height_m`, forward kinematics of pybullet
      at the joint positions), at rest; :meth:`settle` lets it settle with the joints held.
    - The URDF is loaded without ``URDF_MERGE_FIXED_LINKS``: that flag (pybullet 3.2.x)
      drops the pelvis's centre-of-mass offset (0.05 m above its frame), harmless on a fixed
      base and wrong on a moving one. Joints are mapped by name, so the two hip-mount fixed
      joints only shift pybullet's link indices.
    - The rotor shaping (Eq. 14) is made on the whole free system: the base degrees of freedom
      (unactuated, no armature) and the driven joints (held joints assumed still, as on the
      fixed base), with Pinocchio's model of the same base (free flyer, or the composite
      x-z-pitch joint), under the last step's ground contacts (:meth:`prepare`,
      docs/walking.md).
    - :meth:`imu`, :meth:`foot_wrench`, :meth:`base_state`: the sensors and the ground truth.
    - :attr:`pushes` (a :class:`~lower_body_sim.push.PushSchedule`, none by default): forces on
      the pelvis's centre of mass in sim time (:attr:`time_s`, 0 after :meth:`settle`); the
      force of the last step is :attr:`push_force_n`, and the shaping counts it.
    """

    def __init__(self, urdf_path: str | Path, actuators: Mapping[str, ActuatorParams], *,
                 base: str = 'floating', friction: float = 0.8, dt_s: float = 1e-3,
                 gravity_m_s2: float = 9.81, gui: bool = False, rotor_model: bool = True,
                 initial_positions: Mapping[str, float] | None = None,
                 robot: Robot = PAPER) -> None:
        from lower_body_description import base as description

        if base not in BASE_MODES or base == 'fixed':
            raise ConfigError('GroundLowerBody', 'base', "'planarized' or 'floating'", base)
        if not (math.isfinite(friction) and friction >= 0.0):
            raise ConfigError('GroundLowerBody', 'friction', 'a finite μ >= 0', friction)
        self.base = base
        self.friction = float(friction)
        self.gravity_m_s2 = float(gravity_m_s2)
        self.source_urdf = Path(urdf_path)
        self.soles = {side: description.sole(side, self.source_urdf)
                      for side in description.FEET}
        self._nb = 3 if base == 'planarized' else 6  # base degrees of freedom
        self._accel = np.zeros(3)
        self._base_cache: BaseState | None = None
        self.pushes = PushSchedule()
        self.push_force_n = np.zeros(3)  # the push of the last step (N, world)
        self._steps = 0  # steps since the reset or the settle: the pushes' clock
        self.standing_height_m = float('nan')
        load = (description.planarized_urdf(self.source_urdf) if base == 'planarized'
                else self.source_urdf)
        self._description = description
        super().__init__(load, actuators, dt_s=dt_s, gravity_m_s2=gravity_m_s2, gui=gui,
                         rotor_model=rotor_model, initial_positions=initial_positions,
                         robot=robot)

    # --- set-up ---------------------------------------------------------------------------

    def _load(self, urdf: Path, gravity_m_s2: float) -> None:
        p, cid = self._p, self._client
        # without URDF_MERGE_FIXED_LINKS: it drops the pelvis's centre-of-mass offset
        self._load_body(urdf, gravity_m_s2, fixed_base=self.base == 'planarized',
                        flags=p.URDF_USE_INERTIA_FROM_FILE)
        if self._base_index:  # the planarizer's joints are free: no motor, no damping
            p.setJointMotorControlArray(self._body, self._base_index, p.VELOCITY_CONTROL,
                                        forces=[0.0] * 3, physicsClientId=cid)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        self._ground = p.createMultiBody(0.0, plane, physicsClientId=cid)
        p.changeDynamics(self._ground, -1, lateralFriction=self.friction, restitution=0.0,
                         physicsClientId=cid)
        for link in self._foot_index.values():
            p.changeDynamics(self._body, link, lateralFriction=1.0, restitution=0.0,
                             physicsClientId=cid)
        if self.base == 'floating':
            info = p.getDynamicsInfo(self._body, -1, physicsClientId=cid)
            if any(abs(a - b) > 1e-12 for a, b in zip(info[4], (0, 0, 0, 1), strict=True)):
                raise ConfigError(str(urdf), 'pelvis.inertial', 'axes along the pelvis frame',
                                  info[4])
            self._base_com = np.array(info[3])  # the pelvis's centre of mass, pelvis frame

    def _map_joints(self, source: str) -> None:
        p, cid = self._p, self._client
        by_name: dict[str, int] = {}
        by_child: dict[str, int] = {}
        for i in range(p.getNumJoints(self._body, physicsClientId=cid)):
            info = p.getJointInfo(self._body, i, physicsClientId=cid)
            by_child[info[12].decode()] = i
            if info[2] != p.JOINT_FIXED:
                by_name[info[1].decode()] = i
        base_joints = self._description.PLANARIZER_JOINTS if self.base == 'planarized' else ()
        legs = sorted(n for n in by_name if n not in base_joints)
        if legs != sorted(self.joint_names) or any(j not in by_name for j in base_joints):
            raise ConfigError(source, 'joints', f'the movable joints {self.joint_names} and '
                              f'{base_joints}', sorted(by_name))
        self._index = [by_name[j] for j in self.joint_names]
        movable = sorted(by_name[j] for j in self.joint_names)
        self._dof = np.array([movable.index(k) for k in self._index])
        self._base_index = [by_name[j] for j in base_joints]
        self._pelvis_index = by_child.get(self._description.PELVIS, -1)  # -1: the base
        self._foot_index = {side: by_child[link]
                            for side, link in self._description.FEET.items()}

    def _load_dynamics(self, urdf: Path, gravity_m_s2: float) -> None:
        """Pinocchio's model of the source URDF on the same base (the shaping's M and b)."""
        from lower_body_description.robot_model import import_pinocchio

        pin = self._pin = import_pinocchio()
        if self.base == 'floating':
            root = pin.JointModelFreeFlyer()
        else:
            root = pin.JointModelComposite()
            for joint in (pin.JointModelPX(), pin.JointModelPZ(), pin.JointModelRY()):
                root.addJoint(joint)
        self._model = pin.buildModelFromUrdf(str(self.source_urdf), root)
        n = len(self.joint_names)
        if tuple(self._model.names[2:]) != self.joint_names or self._model.nv != self._nb + n:
            raise ConfigError(str(self.source_urdf), 'joints',
                              f'the revolute joints {self.joint_names} in this order',
                              tuple(self._model.names))
        self._model.gravity.linear = np.array([0.0, 0.0, -float(gravity_m_s2)])
        self._data = self._model.createData()
        p, cid = self._p, self._client
        names = ({-1: self._description.PELVIS} if self.base == 'floating' else {}) | {
            k: p.getJointInfo(self._body, k, physicsClientId=cid)[12].decode()
            for k in range(p.getNumJoints(self._body, physicsClientId=cid))}
        #: pybullet link index -> Pinocchio's frame of that link (contacts, prepare)
        self._pin_frame = {k: self._model.getFrameId(n, self._pin.FrameType.BODY)
                           for k, n in names.items() if self._model.existFrame(n)}

    # --- state ----------------------------------------------------------------------------

    def _forget_state(self) -> None:
        super()._forget_state()
        self._base_cache = None

    def reset(self, positions, velocities=None) -> None:
        """The joints at ``positions`` (rad) with ``velocities`` (rad/s); the pelvis level at
        x = y = 0 and at rest, at the height where the lowest sole corner touches z = 0."""
        super().reset(positions, velocities)
        self._place_base(0.0)
        lowest = min(self.sole_corners_world()[:, 2])
        self.standing_height_m = -float(lowest)
        self._place_base(self.standing_height_m)
        self._accel = np.zeros(3)
        self._steps = 0

    def _place_base(self, height: float) -> None:
        p, cid = self._p, self._client
        if self.base == 'planarized':
            for k, value in zip(self._base_index, (0.0, height, 0.0), strict=True):
                p.resetJointState(self._body, k, value, 0.0, physicsClientId=cid)
        else:
            com = np.array([0.0, 0.0, height]) + self._base_com  # level: R = I
            p.resetBasePositionAndOrientation(self._body, com.tolist(), [0.0, 0.0, 0.0, 1.0],
                                              physicsClientId=cid)
            p.resetBaseVelocity(self._body, [0.0] * 3, [0.0] * 3, physicsClientId=cid)
        self._forget_state()

    def _link_frame(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """(origin, rotation) of a link's URDF frame in the world."""
        s = self._p.getLinkState(self._body, link, computeForwardKinematics=True,
                                 physicsClientId=self._client)
        return np.array(s[4]), _rotation(s[5])

    def sole_corners_world(self) -> np.ndarray:
        """The eight sole corners (four per foot, right first) in the world, (8, 3)."""
        out = []
        for side, link in self._foot_index.items():
            origin, rot = self._link_frame(link)
            out.extend(origin + rot @ np.array(c) for c in self.soles[side].corners())
        return np.array(out)

    def base_state(self) -> BaseState:
        """The pelvis's pose and velocity now (ground truth; see :class:`BaseState`)."""
        if self._base_cache is not None:
            return self._base_cache
        p, cid = self._p, self._client
        if self.base == 'planarized':
            (x, vx, *_), (z, vz, *_), (th, w, *_) = p.getJointStates(
                self._body, self._base_index, physicsClientId=cid)
            state = BaseState(np.array([x, 0.0, z]),
                              np.array([0.0, math.sin(th / 2), 0.0, math.cos(th / 2)]),
                              np.array([vx, 0.0, vz]), np.array([0.0, w, 0.0]))
        else:
            com, orn = p.getBasePositionAndOrientation(self._body, physicsClientId=cid)
            v_com, w = p.getBaseVelocity(self._body, physicsClientId=cid)
            offset = _rotation(orn) @ self._base_com
            w = np.array(w)
            state = BaseState(np.array(com) - offset, np.array(orn),
                              np.array(v_com) - _cross(w, offset), w)
        self._base_cache = state
        return state

    def imu(self) -> ImuReading:
        """The pelvis IMU now: orientation, body rates and specific force (the acceleration
        of the pelvis origin over the last step, by difference of its velocities)."""
        s = self.base_state()
        rot_t = s.rotation.T
        gravity = np.array([0.0, 0.0, -self.gravity_m_s2])
        return ImuReading(s.orientation.copy(), rot_t @ s.angular_velocity,
                          rot_t @ (self._accel - gravity))

    def foot_wrench(self, side: str) -> FootWrench:
        """The ground's wrench on the ``side`` foot after the last step (see
        :class:`FootWrench`), from pybullet's contact points with the ground."""
        p, cid = self._p, self._client
        link = self._foot_index[side]
        origin, rot = self._link_frame(link)
        center = origin + rot @ np.array(self.soles[side].center)
        force, torque = np.zeros(3), np.zeros(3)
        points = p.getContactPoints(bodyA=self._body, bodyB=self._ground, linkIndexA=link,
                                    physicsClientId=cid)
        for c in points:
            f = (c[9] * np.array(c[7]) + c[10] * np.array(c[11]) + c[12] * np.array(c[13]))
            force += f
            torque += _cross(np.array(c[6]) - center, f)
        return FootWrench(rot.T @ force, rot.T @ torque, len(points))

    def total_mass_kg(self) -> float:
        """The robot's mass (every link of the pybullet body)."""
        p, cid = self._p, self._client
        return float(sum(p.getDynamicsInfo(self._body, k, physicsClientId=cid)[0]
                         for k in range(-1, p.getNumJoints(self._body, physicsClientId=cid))))

    def _pelvis_com_world(self) -> tuple[float, float, float]:
        """The pelvis link's centre of mass in the world (m)."""
        p, cid = self._p, self._client
        return (p.getLinkState(self._body, self._pelvis_index, physicsClientId=cid)[0]
                if self._pelvis_index >= 0 else
                p.getBasePositionAndOrientation(self._body, physicsClientId=cid)[0])

    def apply_base_force(self, force_n, position=None) -> None:
        """An external force (N, world) on the pelvis for the next step, at ``position``
        (world; default the pelvis's centre of mass). Tests: a push."""
        p, cid = self._p, self._client
        at = self._pelvis_com_world() if position is None else position
        p.applyExternalForce(self._body, self._pelvis_index, [float(f) for f in force_n],
                             list(at), p.WORLD_FRAME, physicsClientId=cid)

    @property
    def time_s(self) -> float:
        """Sim time at the start of the next step (s; 0 after :meth:`reset` and
        :meth:`settle`): the clock of :attr:`pushes`."""
        return self._steps * self.dt_s

    def _next_push_n(self) -> np.ndarray | None:
        """The pushes' force (N, world) over the next step, None if there is none."""
        if not self.pushes:
            return None
        force = self.pushes.force_at(self.time_s)
        return force if force.any() else None

    def _push_generalized_force(self, q: np.ndarray, force_n: np.ndarray) -> np.ndarray:
        """Jᵀ F of a force (world) at the pelvis's centre of mass, in Pinocchio's velocity
        coordinates."""
        pin, model, data = self._pin, self._model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        fid = self._pin_frame[self._pelvis_index]
        j6 = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        d = np.array(self._pelvis_com_world()) - data.oMf[fid].translation
        skew = np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])
        return (j6[:3] - skew @ j6[3:]).T @ force_n

    # --- actuation ------------------------------------------------------------------------

    def _pinocchio_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of the Pinocchio model: the base's coordinates, then the joints."""
        q, v = self.read()
        s = self.base_state()
        if self.base == 'planarized':
            th = 2.0 * math.atan2(s.orientation[1], s.orientation[3])
            qb = np.array([s.position[0], s.position[2], th])
            vb = np.array([s.linear_velocity[0], s.linear_velocity[2], s.angular_velocity[1]])
        else:  # free flyer: (x, y, z, qx, qy, qz, qw); velocity in the pelvis frame
            rot_t = s.rotation.T
            qb = np.concatenate([s.position, s.orientation])
            vb = np.concatenate([rot_t @ s.linear_velocity, rot_t @ s.angular_velocity])
        return np.concatenate([qb, q]), np.concatenate([vb, v])

    def prepare(self) -> None:
        """The shaping terms K, c (see :meth:`PybulletLowerBody.prepare`) on the free system:
        the base's degrees of freedom (no actuator, no armature) and the driven joints F,
        held at the ground's contact points of the last step.

        The drive train's accelerations are those of (M_FF + A_F) q̈_F = S_Fᵀ τ + r_F,
        r = −D v − b, under the contacts, each point held still (J_F q̈_F = 0, sticking;
        J̇ v, small for a foot at rest, left out): by Gauss's principle
        q̈_F = P W (S_Fᵀ τ + r_F) with W = (M_FF + A_F)⁻¹ and
        P = I − W J_Fᵀ (J_F W J_Fᵀ)⁺ J_F (a pseudo-inverse: a flat sole gives redundant
        points). Then τ_applied = τ − A_d q̈_d − D_d v_d: pybullet's dynamics under the same
        contacts, M q̈ + b = S τ_applied + Jᵀ λ, give that q̈. Without the contacts an ankle
        in stance would spend its torque on accelerating a rotor that the ground holds
        still, and the robot could not push on the ground. numpy only."""
        if self.cache.ready or not (self.rotor_model and self._d_idx.size):
            return
        pin, model, data, nb = self._pin, self._model, self._data, self._nb
        q, v = self._pinocchio_state()
        m = pin.crba(model, data, q)  # the upper triangle
        b = pin.rnea(model, data, q, v, self._zeros_nv)
        free = self._free
        m_ff = m[self._ff]
        m_ff[self._ff_lower] = m_ff.T[self._ff_lower]
        w = np.linalg.inv(m_ff + self._armature_ff)
        jac = self._contact_jacobian(q) if self.contact_aware_shaping else None
        if jac is not None:
            j_f = jac[:, free]
            wjt = w @ j_f.T
            w = w - wjt @ np.linalg.pinv(j_f @ wjt, rcond=1e-10, hermitian=True) @ wjt.T
        r = -self._damping_f * v[free] - b[free]
        push = self._next_push_n()
        if push is not None:  # the push is known ahead: the drive train answers it too
            r = r + self._push_generalized_force(q, push)[free]
        k = self._eye_d - self._armature_d[:, None] * w[nb:, nb:]
        c = -self._armature_d * (w[nb:] @ r) - self._damping_d * v[self._drive]
        self._set_terms(k, c)

    #: Shape the drive train under the last step's contacts (:meth:`prepare`); False: as if
    #: the robot were in the air (a comparison: it then cannot stand on servoed joints).
    contact_aware_shaping = True

    def _contact_jacobian(self, q: np.ndarray) -> np.ndarray | None:
        """The stacked 3-row Jacobians (world axes, Pinocchio's velocity coordinates) of the
        points where the robot touched the ground in the last step; None if nowhere."""
        p, cid = self._p, self._client
        points = [c for c in p.getContactPoints(bodyA=self._body, bodyB=self._ground,
                                                physicsClientId=cid) if c[9] > 0.0]
        if not points:
            return None
        pin, model, data = self._pin, self._model, self._data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        rows = []
        for c in points:
            link = c[3]
            if link not in frames:
                fid = self._pin_frame[link]
                frames[link] = (data.oMf[fid].translation.copy(), pin.getFrameJacobian(
                    model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
            origin, j6 = frames[link]
            d = np.array(c[5]) - origin  # the point on the robot, from the link's origin
            skew = np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])
            rows.append(j6[:3] - skew @ j6[3:])  # v_point = v_origin + ω × d
        return np.vstack(rows)

    def _driven_changed(self) -> None:
        super()._driven_changed()
        nb = self._nb
        self._zeros_nv = np.zeros(nb + len(self.joint_names))
        self._drive = nb + self._d_idx
        self._free = np.concatenate([np.arange(nb), self._drive])
        self._ff = np.ix_(self._free, self._free)
        self._ff_lower = np.tril_indices(self._free.size, -1)
        self._armature_ff = np.diag(np.concatenate([np.zeros(nb), self._armature_d]))
        self._damping_f = np.concatenate([np.zeros(nb), self._damping_d])
        self._eye_d = np.eye(self._d_idx.size)

    def step(self, torque_link_nm) -> StepResult:
        """As :meth:`PybulletLowerBody.step`; also the IMU's acceleration over the step, and
        the pushes due in it."""
        before = self.base_state().linear_velocity
        push = self._next_push_n()
        if push is not None:
            self.apply_base_force(push)  # pybullet clears it after the step
        self.push_force_n = push if push is not None else np.zeros(3)
        result = super().step(torque_link_nm)
        self._steps += 1
        self._accel = (self.base_state().linear_velocity - before) / self.dt_s
        return result

    def step_position_motors(self, *args, **kwargs) -> None:
        before = self.base_state().linear_velocity
        super().step_position_motors(*args, **kwargs)
        self._accel = (self.base_state().linear_velocity - before) / self.dt_s

    def settle(self, seconds: float) -> None:
        """Step ``seconds`` with every joint held at its position by position motors and no
        command (the robot settles onto its soles); then the driven joints are driven
        again (their position motors off), the held ones stay held."""
        steps = round(float(seconds) / self.dt_s)
        if steps <= 0:
            return
        driven = [j for j, on in zip(self.joint_names, self._driven, strict=True) if on]
        q, _ = self.read()
        held_targets = {j: float(q[i]) for i, j in enumerate(self.joint_names)}
        self.hold_passive(driven, held_targets)
        zeros = np.zeros(len(self.joint_names))
        pushes, self.pushes = self.pushes, PushSchedule()  # no push before sim time 0
        for _ in range(steps):
            self.step(zeros)
        self.release(driven)
        self.pushes, self._steps = pushes, 0  # sim time starts after the settle
