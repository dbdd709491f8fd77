"""The computed torque's model on the ground: the planarized robot (its pelvis on x, z and
pitch, as the sim's planarizer) with the contact wrenches the feet measure.

On the ground the fixed-base model is wrong: it hangs every leg from a pelvis that is
bolted in place, so it gives a stance leg the torque that holds that leg up in the air
instead of the one that carries the robot. The floating-base equation of motion, with the
base's coordinates b (unactuated) and the joints' q,

    M(b, q) (b̈, q̈) + h(b, q, ḃ, q̇) = (0, τ) + Σ_feet J_footᵀ F_foot,

gives the joints' torques τ = [M (b̈, u) + h − Σ J_footᵀ F_foot]_q for commanded joint
accelerations u (the computed-torque law's, :mod:`lower_body_control.planner`), the base's
acceleration b̈ and the measured wrenches F (force and moment on each sole, about its centre,
in the sole frame: a LOCAL spatial force at the sole frame, so J is the sole frame's LOCAL
Jacobian). The base's pitch and pitch rate come from the IMU; its x and z enter neither M
nor h (a translation), and its velocity and acceleration are the walk's planned pelvis
motion. Pinocchio: RNEA on the model with a composite PX-PZ-RY root joint. On the free base
(``base: floating``) the same with a free-flyer root: :mod:`.floating_dynamics`;
:func:`ground_inverse_dynamics` picks the model of a base.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from lower_body_control.walking.leg_ik import add_sole_frames
from lower_body_description.paths import urdf_path
from lower_body_description.robot_model import import_pinocchio
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import LEGS, PAPER, Robot

#: Base coordinates of the planarized model: x, z, pitch.
NB = 3
#: Where the contact wrenches come from: the feet's sensors, or the walking pattern.
CONTACTS = ('measured', 'planned')


def planned_wrenches(sample, mass_kg: float, gravity_m_s2: float) -> dict[str, np.ndarray]:
    """Each sole's wrench (f, τ) in its frame, about its centre, that the pattern's
    ``sample`` (:class:`.pattern.WalkingSample`) implies: the total ground force
    m (ẍ_com + g ẑ) acting at the model's ZMP; in single support all of it on the stance
    sole, in double support shared by where the ZMP lies between the soles' centres (the
    same lateral offset of both centres of pressure keeps the moment about the ZMP zero).
    The soles are flat (yaw only)."""
    force = mass_kg * (np.asarray(sample.com_acceleration, float) + [0.0, 0.0, gravity_m_s2])
    zmp = np.asarray(sample.zmp, float)
    centre = {side: np.asarray(sample.soles[side].pose[:2], float) for side in LEGS}
    if sample.support in LEGS:
        share = {side: float(side == sample.support) for side in LEGS}
    else:
        a, b = centre['right'], centre['left']
        d = b - a
        alpha = float(np.clip(np.dot(zmp - a, d) / np.dot(d, d), 0.0, 1.0))
        share = {'right': 1.0 - alpha, 'left': alpha}
    offset = zmp - sum(share[side] * centre[side] for side in LEGS)
    out = {}
    for side in LEGS:
        yaw = float(sample.soles[side].pose[3])
        c, s = math.cos(yaw), math.sin(yaw)
        rot_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> sole
        f = share[side] * force
        lever = np.append(offset if sample.support not in LEGS else zmp - centre[side], 0.0)
        out[side] = np.concatenate([rot_t @ f, rot_t @ np.cross(lever, f)])
    return out


def rnea_with_contacts(pin, model, data, q, v, a, frames: Mapping[str, int],
                       wrenches: Mapping[str, np.ndarray]) -> np.ndarray:
    """The generalised forces [base, joints] for accelerations ``a`` at (``q``, ``v``) with
    each sole's wrench (in its own frame, ``frames[side]``) acting on the robot:
    τ = RNEA(q, v, a) − Σ J_soleᵀ F_sole."""
    tau = np.array(pin.rnea(model, data, q, v, a))
    for side in LEGS:
        jac = pin.computeFrameJacobian(model, data, q, frames[side], pin.ReferenceFrame.LOCAL)
        tau -= jac.T @ wrenches[side]
    return tau


def load_ground_model(root, robot: Robot, nb: int):
    """Pinocchio's model of ``robot``'s URDF under the base joint ``root`` (``nb`` velocity
    coordinates), its joints checked."""
    pin = import_pinocchio()
    model = pin.buildModelFromUrdf(str(urdf_path(robot.name)), root)
    joints = robot.all_joints
    if tuple(model.names[2:]) != joints or model.nv != nb + len(joints):
        raise InvalidInputError(f'the ground model needs the joints {joints}')
    return model


def ground_inverse_dynamics(base: str, contacts: str = 'planned', robot: Robot = PAPER):
    """The ground walk's feed-forward model of ``base``: :class:`PlanarizedInverseDynamics`
    or :class:`.floating_dynamics.FloatingInverseDynamics`."""
    if base == 'planarized':
        return PlanarizedInverseDynamics(contacts, robot)
    if base == 'floating':
        from lower_body_control.walking.floating_dynamics import FloatingInverseDynamics
        return FloatingInverseDynamics(contacts, robot)
    raise InvalidInputError(f"the ground models are for base 'planarized' or 'floating', "
                            f'got {base!r}')


class PlanarizedInverseDynamics:
    """``inverse_dynamics(q, v, u)`` over the robot's joints (the interface of
    :class:`lower_body_control.dynamics.RigidBodyDynamics`), on the planarized floating
    base with the last :meth:`measure`-d IMU pitch and foot wrenches and the base motion of
    :meth:`at_task_time`. Not thread-safe."""

    def __init__(self, contacts: str = 'measured', robot: Robot = PAPER):
        if contacts not in CONTACTS:
            raise InvalidInputError(f'contacts must be one of {CONTACTS}, got {contacts!r}')
        self.contacts = contacts
        pin = self._pin = import_pinocchio()
        root = pin.JointModelComposite()
        for joint in (pin.JointModelPX(), pin.JointModelPZ(), pin.JointModelRY()):
            root.addJoint(joint)
        self.model = load_ground_model(root, robot, NB)
        self.frame = add_sole_frames(self.model)
        self.data = self.model.createData()
        self.pitch_rad = 0.0
        self.pitch_rate_rad_s = 0.0
        self.base_velocity = np.zeros(2)      # x, z [m/s]
        self.base_acceleration = np.zeros(2)  # x, z [m/s²]
        self.planned: dict | None = None      # the pattern's wrenches ('planned')
        # until a reading comes: standing, the weight shared by the soles' centres
        self.mass_kg = float(sum(i.mass for i in self.model.inertias))
        weight = self.mass_kg * -float(self.model.gravity.linear[2])
        self.wrenches = {side: np.array([0.0, 0.0, weight / 2, 0.0, 0.0, 0.0]) for side in LEGS}

    def measure_reading(self, reading) -> None:
        """:meth:`measure` of a ground reading (``lower_body_master.ground_sensors``)."""
        self.measure(reading.pitch_rad, reading.pitch_rate_rad_s, reading.wrenches)

    def measure(self, pitch_rad: float, pitch_rate_rad_s: float,
                wrenches: Mapping[str, np.ndarray]) -> None:
        """The IMU's pitch and pitch rate, each sole's wrench (f, τ) in its frame."""
        values = [pitch_rad, pitch_rate_rad_s, *np.concatenate(
            [np.asarray(wrenches[side], float) for side in LEGS])]
        if not all(math.isfinite(v) for v in values):
            raise InvalidInputError('non-finite IMU or wrench reading')
        self.pitch_rad, self.pitch_rate_rad_s = float(pitch_rad), float(pitch_rate_rad_s)
        self.wrenches = {side: np.asarray(wrenches[side], float).copy() for side in LEGS}

    def at_task_time(self, task, t_s: float) -> None:
        """The planned pelvis velocity and acceleration (x, z) of ``task`` at ``t_s``, if
        it plans one (:meth:`lower_body_control.ground_walk.GroundWalkTask.pelvis_motion`)."""
        motion = getattr(task, 'pelvis_motion', None)
        if motion is None:
            return
        _, v, a = motion(t_s)
        self.base_velocity = np.array([v[0], v[2]])
        self.base_acceleration = np.array([a[0], a[2]])
        if self.contacts == 'planned' and hasattr(task, 'pattern_sample'):
            self.planned = planned_wrenches(task.pattern_sample(t_s), self.mass_kg,
                                            -float(self.model.gravity.linear[2]))

    def inverse_dynamics(self, q, v, a) -> np.ndarray:
        """The joints' torques [N·m] for joint accelerations ``a`` at (``q``, ``v``)."""
        pin, model, data = self._pin, self.model, self.data
        qf = np.concatenate([[0.0, 0.0, self.pitch_rad], np.asarray(q, float)])
        vf = np.concatenate([[*self.base_velocity, self.pitch_rate_rad_s],
                             np.asarray(v, float)])
        af = np.concatenate([[*self.base_acceleration, 0.0], np.asarray(a, float)])
        wrenches = self.planned if self.contacts == 'planned' and self.planned is not None \
            else self.wrenches
        return rnea_with_contacts(pin, model, data, qf, vf, af, self.frame, wrenches)[NB:]
