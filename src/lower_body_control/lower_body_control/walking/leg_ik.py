"""Inverse kinematics of each leg with Pinocchio: pelvis and sole poses to joint angles.

Each leg is hip yaw (z), hip roll (x), hip pitch, knee, ankle pitch (y), so the sole's
orientation in the pelvis frame is exactly R = Rz(q_yaw) Rx(q_roll) Ry(q_hip + q_knee +
q_ankle): its ZXY Euler angles (yaw ψ, roll φ, pitch θ). Five joints reach five of the six
pose coordinates; without an ankle roll joint the foot's roll is not free (it is the hip
roll, which the foot's lateral position fixes). The task therefore is the sole centre's
position (3) and its yaw and pitch (2), all in the pelvis frame; the target's roll is
dropped, and the solution reports the roll it gives (:attr:`LegSolution.foot_roll_rad`).

Solver: damped least squares (Levenberg-Marquardt, constant damping λ) on that 5-D error,
Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e, with J the sole frame's Pinocchio Jacobian (linear rows, and
the angular rows mapped to Euler rates: ω = [ẑ, Rz x̂, Rz Rx ŷ] (ψ̇, φ̇, θ̇)); each
iterate is clipped into the URDF's joint limits, so a target that needs a joint beyond them
ends at the limit and is reported not reached.

On the ``ankle_roll`` robot (six joints a leg, the ankle roll last) the sole's orientation
is Rz Rx Ry(q_hip + q_knee + q_ankle) Rx(q_ankle_roll): six joints reach all six pose
coordinates, so the task is the full pose: position (3) and the ZXY yaw, roll and pitch
(3), the target's roll included.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from lower_body_control.walking.standing import robot_com
from lower_body_description.base import FEET, sole
from lower_body_description.robot_model import build_pinocchio_model, import_pinocchio
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import LEGS, PAPER, Robot

#: Convergence: position [m] and angle [rad] error of a reached target.
TOL_M = 1e-9
TOL_RAD = 1e-9
#: The first guess of d(CoM)/d(pelvis) with the soles held, per axis: the mass above the
#: legs and about half the legs' (0.8 for this robot's 20.9-kg pelvis and 7.0-kg legs).
COM_RATE = 0.8


def zxy_angles(rotation: np.ndarray) -> tuple[float, float, float]:
    """(ψ, φ, θ) with ``rotation`` = Rz(ψ) Rx(φ) Ry(θ), |φ| ≤ π/2."""
    r = np.asarray(rotation)
    roll = math.asin(max(-1.0, min(1.0, r[2, 1])))
    return math.atan2(-r[0, 1], r[1, 1]), roll, math.atan2(-r[2, 0], r[2, 2])


def sole_pose(x_m: float, y_m: float, z_m: float, yaw_rad: float, pitch_rad: float = 0.0):
    """The SE3 of a sole at (x, y, z) with yaw and pitch: Rz(yaw) Ry(pitch)."""
    pin = import_pinocchio()
    rot = pin.utils.rotate('z', yaw_rad) @ pin.utils.rotate('y', pitch_rad)
    return pin.SE3(rot, np.array([x_m, y_m, z_m], float))


@dataclass(frozen=True)
class LegSolution:
    """One leg's IK result: its five angles [rad], whether the target was reached (within
    :data:`TOL_M`, :data:`TOL_RAD`), the remaining 5-D error (m, m, m, rad, rad), the
    joints left at a limit, the foot roll the solution gives [rad], the iterations."""

    side: str
    q_rad: np.ndarray
    reached: bool
    error: np.ndarray
    at_limit: tuple[str, ...]
    foot_roll_rad: float
    iterations: int



def add_sole_frames(model) -> dict[str, int]:
    """Add each foot's ``<side>_sole`` frame (its collision box's bottom centre,
    :func:`lower_body_description.base.sole`) to the Pinocchio ``model``; their ids by side."""
    pin = import_pinocchio()
    frames = {}
    for side in LEGS:
        foot = model.frames[model.getFrameId(FEET[side])]
        placement = foot.placement * pin.SE3(np.eye(3), np.array(sole(side).center))
        frames[side] = model.addFrame(pin.Frame(f'{side}_sole', foot.parentJoint, placement,
                                                pin.FrameType.OP_FRAME))
    return frames

class LegIk:
    """IK of both legs on the fixed-base model (the pelvis is the root), sole centres as
    the end frames (``<side>_sole``: the foot's collision-box bottom centre). Not
    thread-safe: one instance per thread (it owns a ``pinocchio.Data`` and the CoM
    Jacobian estimate of :meth:`solve_com`)."""

    def __init__(self, damping: float = 1e-3, max_iter: int = 100, robot: Robot = PAPER):
        self._pin = import_pinocchio()
        self.robot = robot
        self.model, _ = build_pinocchio_model(robot=robot)
        self.damping, self.max_iter = float(damping), int(max_iter)
        self.frame = add_sole_frames(self.model)
        self.data = self.model.createData()
        self.lower = np.array(self.model.lowerPositionLimit)
        self.upper = np.array(self.model.upperPositionLimit)
        self._cols = {side: np.array([robot.index(j) for j in robot.leg_joints(side)])
                      for side in LEGS}
        #: The Euler rates in the task: (yaw, pitch) for five joints a leg, all three for six.
        self._angles = [0, 1, 2] if len(robot.leg) == 6 else [0, 2]
        self._com_jacobian = COM_RATE * np.eye(3)

    # --- forward kinematics ------------------------------------------------------------------

    def sole_in_pelvis(self, side: str, q_all: np.ndarray) -> Any:
        """The ``side`` sole's SE3 in the pelvis frame at the ten angles ``q_all``."""
        self._pin.framesForwardKinematics(self.model, self.data, np.asarray(q_all, float))
        return self.data.oMf[self.frame[side]].copy()

    def com_in_pelvis(self, q_all: np.ndarray) -> np.ndarray:
        """The whole robot's centre of mass in the pelvis frame [m] (the pelvis's own mass
        included: :func:`.standing.robot_com`)."""
        return robot_com(self.model, self.data, q_all)

    # --- inverse kinematics ------------------------------------------------------------------

    def solve_leg(self, side: str, pelvis: Any, target: Any,
                  q_all: np.ndarray) -> LegSolution:
        """The ``side`` leg's angles that put its sole at ``target`` (world SE3; its roll
        dropped) with the pelvis at ``pelvis`` (world SE3), from the guess ``q_all``
        (every joint's angle; the other leg's are kept). The target's roll counts on the
        ``ankle_roll`` robot only."""
        if side not in LEGS:
            raise InvalidInputError(f'unknown leg {side!r}')
        pin, cols = self._pin, self._cols[side]
        goal = pelvis.actInv(target)
        target_angles = np.array(zxy_angles(goal.rotation))[self._angles]
        q = np.clip(np.array(q_all, float), self.lower, self.upper)
        n = 3 + len(self._angles)
        error = np.full(n, np.inf)
        for iteration in range(self.max_iter + 1):
            pin.framesForwardKinematics(self.model, self.data, q)
            now = self.data.oMf[self.frame[side]]
            yaw, roll, pitch = angles = zxy_angles(now.rotation)
            turn = [math.remainder(t - a, 2 * math.pi)
                    for t, a in zip(target_angles, np.array(angles)[self._angles], strict=True)]
            error = np.concatenate([goal.translation - now.translation, turn])
            if np.all(np.abs(error[:3]) <= TOL_M) and np.all(np.abs(error[3:]) <= TOL_RAD):
                break
            if iteration == self.max_iter:
                break
            jac = pin.computeFrameJacobian(self.model, self.data, q, self.frame[side],
                                           pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:, cols]
            rates = np.linalg.solve(self._euler_map(yaw, roll), jac[3:])  # (ψ̇, φ̇, θ̇) rows
            task = np.vstack([jac[:3], rates[self._angles]])
            step = task.T @ np.linalg.solve(task @ task.T + self.damping ** 2 * np.eye(n),
                                            error)
            q[cols] = np.clip(q[cols] + step, self.lower[cols], self.upper[cols])
        reached = bool(np.all(np.abs(error[:3]) <= TOL_M) and np.all(np.abs(error[3:]) <= TOL_RAD))
        limit = [self.robot.all_joints[c] for c in cols
                 if q[c] <= self.lower[c] + 1e-12 or q[c] >= self.upper[c] - 1e-12]
        return LegSolution(side, q[cols].copy(), reached, error, tuple(limit),
                           zxy_angles(self.sole_in_pelvis(side, q).rotation)[1], iteration)

    def solve(self, pelvis: Any, targets: Mapping[str, Any],
              q_all: np.ndarray) -> tuple[np.ndarray, dict[str, LegSolution]]:
        """Both legs: (every joint's angle, each leg's :class:`LegSolution`)."""
        q = np.array(q_all, float)
        out = {}
        for side in LEGS:
            out[side] = self.solve_leg(side, pelvis, targets[side], q)
            q[self._cols[side]] = out[side].q_rad
        return q, out

    def solve_com(self, com_m: np.ndarray, pelvis_rotation: np.ndarray,
                  targets: Mapping[str, Any], q_all: np.ndarray, pelvis_guess_m: np.ndarray,
                  tol_m: float = 1e-9, max_iter: int = 50,
                  ) -> tuple[Any, np.ndarray, dict[str, LegSolution]]:
        """The pelvis pose (its orientation given) that puts the robot's CoM at ``com_m``
        (world) with the soles at ``targets``, and the legs' angles there.

        Broyden's method on CoM(pelvis position), the legs solved again at each position:
        with the soles held the CoM moves with the pelvis at a rate below one (the legs'
        mass stays behind), coupled across axes by the legs' bending. The Jacobian estimate
        starts at :data:`COM_RATE` I and is kept for the next call (it changes little from
        one tick to the next)."""
        pin = self._pin
        position = np.array(pelvis_guess_m, float)
        q, legs = np.array(q_all, float), {}
        jac, last = self._com_jacobian, None
        for _ in range(max_iter):
            pelvis = pin.SE3(np.asarray(pelvis_rotation, float), position)
            q, legs = self.solve(pelvis, targets, q)
            com = pelvis.act(self.com_in_pelvis(q))
            miss = np.asarray(com_m, float) - com
            if np.all(np.abs(miss) <= tol_m):
                break
            if last is not None:  # Broyden's update from the last step
                step, shift = position - last[0], com - last[1]
                if step @ step > 0.0:
                    jac = jac + np.outer(shift - jac @ step, step) / (step @ step)
            last = (position, com)
            position = position + np.linalg.solve(jac, miss)
        if np.all(np.isfinite(jac)) and abs(np.linalg.det(jac)) > 1e-3:
            self._com_jacobian = jac
        return pelvis, q, legs

    @staticmethod
    def _euler_map(yaw: float, roll: float) -> np.ndarray:
        """E with ω = E (ψ̇, φ̇, θ̇) for R = Rz(ψ) Rx(φ) Ry(θ): columns ẑ, Rz x̂, Rz Rx ŷ."""
        cy, sy, cr, sr = math.cos(yaw), math.sin(yaw), math.cos(roll), math.sin(roll)
        return np.array([[0.0, cy, -sy * cr], [0.0, sy, cy * cr], [1.0, 0.0, sr]])
