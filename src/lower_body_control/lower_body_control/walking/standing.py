"""The standing posture the walk starts from, and what it fixes: the CoM height of the
linear inverted pendulum, the pelvis height and the hip spacing (the step width).

Both feet flat on the ground (hip + knee + ankle pitch = 0), knees bent so that the legs
can shorten and lengthen while walking (a straight knee is the leg's singularity).
Everything is the fixed-base Pinocchio model's forward kinematics at that posture, in the
pelvis frame; the sole is the foot's collision-box bottom face (``base.sole``).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from lower_body_description.base import FEET, sole
from lower_body_description.robot_model import build_pinocchio_model, import_pinocchio
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import LEGS, PAPER, Robot

#: The walking stance: hip pitch, knee, ankle pitch [rad] of both legs (feet flat).
STANDING_PITCH_RAD = {'hip_pitch': -0.3, 'knee_pitch': 0.6, 'ankle_pitch': -0.3}
#: Gravity [m/s^2], the sim's.
GRAVITY_M_S2 = 9.81


def robot_com(model, data, q: np.ndarray) -> np.ndarray:
    """The whole robot's centre of mass [m] in the pelvis frame on the fixed-base Pinocchio
    model. ``pinocchio.centerOfMass`` of a fixed-base model sums the bodies of the joints
    only: the root link's own inertia (here the pelvis, 20.93 of the 35 kg, the upper body)
    sits on the universe (``model.inertias[0]``) and is left out, so it is added here."""
    pin = import_pinocchio()
    legs = np.array(pin.centerOfMass(model, data, np.asarray(q, float)))
    m_legs = float(data.mass[0])
    root = model.inertias[0]
    return (m_legs * legs + root.mass * np.array(root.lever)) / (m_legs + root.mass)


def standing_posture(pitch_rad: Mapping[str, float] | None = None,
                     robot: Robot = PAPER) -> np.ndarray:
    """The joint angles [rad] (``robot.all_joints`` order) of the standing posture."""
    pitch = dict(STANDING_PITCH_RAD if pitch_rad is None else pitch_rad)
    return np.array([pitch.get(name.partition('_')[2], 0.0) for name in robot.all_joints])


@dataclass(frozen=True)
class StandingGeometry:
    """The standing posture's geometry, in the pelvis frame [m] (x forward, z up)."""

    posture_rad: np.ndarray
    com_in_pelvis_m: np.ndarray
    sole_in_pelvis_m: Mapping[str, np.ndarray]

    @property
    def ground_z_m(self) -> float:
        """The sole plane's height in the pelvis frame (both soles level)."""
        return float(np.mean([p[2] for p in self.sole_in_pelvis_m.values()]))

    @property
    def com_height_m(self) -> float:
        """z_c: the CoM's height above the sole plane (the inverted pendulum's length)."""
        return float(self.com_in_pelvis_m[2] - self.ground_z_m)

    @property
    def pelvis_height_m(self) -> float:
        """The pelvis origin's height above the sole plane."""
        return -self.ground_z_m

    @property
    def hip_spacing_m(self) -> float:
        """The lateral distance between the two soles' centres (= between the hips)."""
        return float(self.sole_in_pelvis_m['left'][1] - self.sole_in_pelvis_m['right'][1])


def standing_geometry(posture_rad: np.ndarray | None = None,
                      robot: Robot = PAPER) -> StandingGeometry:
    """The :class:`StandingGeometry` of ``robot`` at ``posture_rad`` (default
    :func:`standing_posture`), from its URDF."""
    pin = import_pinocchio()
    q = standing_posture(robot=robot) if posture_rad is None else np.asarray(posture_rad, float)
    n = len(robot.all_joints)
    if q.shape != (n,):
        raise InvalidInputError(f'a posture has {n} angles, got {q.shape}')
    model, data = build_pinocchio_model(robot=robot)
    com = robot_com(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    soles = {}
    for side in LEGS:
        foot = data.oMf[model.getFrameId(FEET[side])]
        soles[side] = np.array(foot.act(np.array(sole(side).center)))
    return StandingGeometry(q.copy(), com, soles)
