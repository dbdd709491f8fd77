"""The computed torque's model on the free base (``base: floating``): the robot under a
free-flyer root with the walk's contact wrenches (:mod:`.ground_dynamics` derives the law).

τ = [M (b̈, u) + h − Σ J_soleᵀ F_sole] over the joints, Pinocchio's RNEA with the free flyer
q_b = (x, y, z, quaternion), v_b = (Rᵀ ṗ, ω_pelvis) in the pelvis frame. The base's
orientation and body rates are the IMU's (its yaw counts from the start heading, as the
pattern's world does); its linear velocity and acceleration are the walk's planned pelvis
motion, turned into the pelvis frame: v̇_b = Rᵀ p̈ − ω × Rᵀ ṗ (the derivative of the body
velocity); its angular acceleration is taken 0 (the plan keeps the pelvis level).
"""
from __future__ import annotations

import math

import numpy as np
from lower_body_control.walking.ground_dynamics import (
    CONTACTS,
    load_ground_model,
    planned_wrenches,
    rnea_with_contacts,
)
from lower_body_control.walking.leg_ik import add_sole_frames
from lower_body_description.robot_model import import_pinocchio
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import LEGS, PAPER, Robot

#: Velocity coordinates of the free flyer.
NB = 6


class FloatingInverseDynamics:
    """``inverse_dynamics(q, v, u)`` over the robot's joints on the free base, with the last
    :meth:`measure_reading`'s IMU and wrenches and the base motion of :meth:`at_task_time`
    (the interface of :class:`.ground_dynamics.PlanarizedInverseDynamics`). Not
    thread-safe."""

    def __init__(self, contacts: str = 'planned', robot: Robot = PAPER):
        if contacts not in CONTACTS:
            raise InvalidInputError(f'contacts must be one of {CONTACTS}, got {contacts!r}')
        self.contacts = contacts
        pin = self._pin = import_pinocchio()
        self.model = load_ground_model(pin.JointModelFreeFlyer(), robot, NB)
        self.frame = add_sole_frames(self.model)
        self.data = self.model.createData()
        self.orientation = np.array([0.0, 0.0, 0.0, 1.0])  # x, y, z, w
        self.rates_rad_s = np.zeros(3)                      # body frame
        self.velocity_m_s = np.zeros(3)                     # world
        self.acceleration_m_s2 = np.zeros(3)                # world
        self.planned: dict | None = None
        self.mass_kg = float(sum(i.mass for i in self.model.inertias))
        self.gravity_m_s2 = -float(self.model.gravity.linear[2])
        weight = self.mass_kg * self.gravity_m_s2
        self.wrenches = {side: np.array([0.0, 0.0, weight / 2, 0.0, 0.0, 0.0]) for side in LEGS}

    def measure_reading(self, reading) -> None:
        """The IMU's orientation and body rates and each sole's wrench of a ground reading
        (``lower_body_master.ground_sensors.GroundReading``)."""
        values = [*reading.orientation, *reading.angular_velocity, *np.concatenate(
            [np.asarray(reading.wrenches[side], float) for side in LEGS])]
        if not all(math.isfinite(v) for v in values):
            raise InvalidInputError('non-finite IMU or wrench reading')
        quat = np.asarray(reading.orientation, float)
        self.orientation = quat / np.linalg.norm(quat)
        self.rates_rad_s = np.asarray(reading.angular_velocity, float)
        self.wrenches = {side: np.asarray(reading.wrenches[side], float).copy()
                         for side in LEGS}

    def at_task_time(self, task, t_s: float) -> None:
        """The planned pelvis velocity and acceleration of ``task`` at ``t_s``, and the
        pattern's wrenches (``contacts: planned``)."""
        motion = getattr(task, 'pelvis_motion', None)
        if motion is None:
            return
        _, v, a = motion(t_s)
        self.velocity_m_s, self.acceleration_m_s2 = np.asarray(v, float), np.asarray(a, float)
        if self.contacts == 'planned' and hasattr(task, 'pattern_sample'):
            self.planned = planned_wrenches(task.pattern_sample(t_s), self.mass_kg,
                                            self.gravity_m_s2)

    def inverse_dynamics(self, q, v, a) -> np.ndarray:
        """The joints' torques [N·m] for joint accelerations ``a`` at (``q``, ``v``)."""
        pin, model, data = self._pin, self.model, self.data
        x, y, z, w = self.orientation
        rot_t = pin.Quaternion(w, x, y, z).toRotationMatrix().T
        omega = self.rates_rad_s
        v_body = rot_t @ self.velocity_m_s
        a_body = rot_t @ self.acceleration_m_s2 - np.cross(omega, v_body)
        qf = np.concatenate([np.zeros(3), self.orientation, np.asarray(q, float)])
        vf = np.concatenate([v_body, omega, np.asarray(v, float)])
        af = np.concatenate([a_body, np.zeros(3), np.asarray(a, float)])
        wrenches = self.planned if self.contacts == 'planned' and self.planned is not None \
            else self.wrenches
        return rnea_with_contacts(pin, model, data, qf, vf, af, self.frame, wrenches)[NB:]
