"""The master's task logic: what every joint should do next, free of ROS.

Each task tick (default 200 Hz) :meth:`Planner.setpoints` turns the active task (hold,
a planned trajectory, later the gait) and the measured joint state into one
:class:`~lower_body_msgs_py.values.Setpoint` per driven joint, valid until the next tick.

In ``ctc`` mode the set-point also carries the joint's share of the computed-torque law
(Eq. 41-45) from the Pinocchio model at the *measured* state: with
u = q̈_d + Kd ė + Kp e, τ_i = (M u)_i + H_i + G_i is split into the slave's own part
m_i·u_i (m_i its constant nominal inertia, recomputed at 1 kHz in the slave) and the
feed-forward share τ_ff,i = (M u)_i − m_i u_i + H_i + G_i sent here. M, H, G are the
rigid-body terms; the drive train's own η²I_a·u + (B + η²B_a)·q̇ is the slave's (it knows its
actuator), so m_i is the rigid-body M_ii at the home posture.

Planned ahead (the master sends the set-points of t + L·T at the tick at t, L its
``setpoint_lookahead``), the state at t + L·T is not measured yet. It is predicted as the
desired state there plus the tracking error measured at t, against the desired motion the
slaves were tracking at t (the set-point sent for t, extrapolated as they do). So u carries
the error measured at t, and M, H, G are evaluated where the joint is expected to be. For a
trajectory the slaves track exactly this is the measured-state law itself.

With a link compensation (:class:`~lower_body_control.link_compensation.SagCompensation`,
the master's ``link_compensation: sag``; ``ppd`` only) the set-points carry the motor
reference θ_d = q_d + K⁻¹ g(q_d) and its rates instead of q_d: the servo's error is then the
motor's against the reference that puts the link on q_d. ``ctc`` refuses it: its rigid-body
law assumes stiff joints (on the flexible sim ctc is lost with or without the offset;
docs/flexible-links.md).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
from lower_body_control.servo import servo_config
from lower_body_msgs_py.joints import PAPER, Robot
from lower_body_msgs_py.values import Setpoint


class Task(Protocol):
    """Desired motion of the driven joints as a function of task time."""

    end_time: float  # task time [s] at which the task is complete

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired (q, q̇, q̈) of the driven joints at task time ``t_s``."""


@dataclass(frozen=True)
class HoldTask:
    """Stay at fixed positions."""

    positions_rad: np.ndarray
    end_time: float = float('inf')

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zeros = np.zeros_like(self.positions_rad)
        return self.positions_rad, zeros, zeros


@dataclass(frozen=True)
class ServoModel:
    """What the master must know of the slaves' servos for the ctc split."""

    kp: np.ndarray                  # 1/s², per driven joint
    kd: np.ndarray                  # 1/s
    nominal_inertia_kg_m2: np.ndarray  # m_i = rigid-body M_ii(q_home), link side

    @classmethod
    def of_slaves(cls, joints: Sequence[str], mode: str, omega_n: float = 0.0,
                  zeta: float = 1.0, robot: Robot = PAPER) -> ServoModel:
        """The slaves' gains and nominal inertias, from the same design the slaves use."""
        configs = [servo_config(j, mode, omega_n, zeta, robot=robot) for j in joints]
        return cls(kp=np.array([c.gains.kp for c in configs]),
                   kd=np.array([c.gains.kd for c in configs]),
                   nominal_inertia_kg_m2=np.array(
                       [c.actuator.link_inertia_nominal_kg_m2 for c in configs]))


class Planner:
    """Set-points for the driven joints, task after task.

    ``joints`` are the driven joints; ``dynamics`` (a
    :class:`~lower_body_control.dynamics.RigidBodyDynamics` over ``robot.all_joints``) is
    needed for ``mode='ctc'`` only; the measured states carry every joint of ``robot``.
    """

    def __init__(self, joints: Sequence[str], mode: str, task_period_ns: int,
                 servo: ServoModel | None = None, dynamics=None, compensation=None,
                 robot: Robot = PAPER):
        if mode == 'ctc' and (servo is None or dynamics is None):
            raise ValueError('ctc mode needs the servo model and the rigid-body dynamics')
        if mode == 'ctc' and compensation is not None:
            raise ValueError('the link compensation is for ppd: ctc\'s rigid-body law '
                             'assumes stiff joints')
        self.joints = tuple(joints)
        self.robot = robot
        self.index = np.array([robot.index(j) for j in self.joints])
        self.mode = mode
        self.period_ns = task_period_ns
        self.servo = servo
        self.dynamics = dynamics
        self.compensation = compensation  # a SagCompensation, or None: the reference is q_d
        self.task: Task | None = None
        self.task_name = 'idle'
        self.task_start_ns = 0
        self.last_desired: np.ndarray | None = None
        self._sent: deque[list[Setpoint]] = deque(maxlen=8)  # the newest sent, per tick

    # --- tasks -----------------------------------------------------------------------------

    def run(self, task: Task, start_ns: int, name: str) -> None:
        """Start ``task`` with its time origin at ``start_ns``."""
        self.task, self.task_start_ns, self.task_name = task, start_ns, name

    def hold(self, positions_rad: np.ndarray, now_ns: int) -> None:
        """Hold ``positions_rad`` (driven joints) from now on."""
        self.run(HoldTask(np.asarray(positions_rad, float)), now_ns, 'hold')

    def task_time_s(self, t_ns: int) -> float:
        """Time since the active task started [s]."""
        return (t_ns - self.task_start_ns) * 1e-9

    def task_done(self, t_ns: int) -> bool:
        """The active task has reached its end."""
        return self.task is not None and self.task_time_s(t_ns) >= self.task.end_time

    # --- the tick --------------------------------------------------------------------------

    def setpoints(self, t_ns: int, q_all: np.ndarray, v_all: np.ndarray,
                  measured_ns: int | None = None) -> list[Setpoint]:
        """One set-point per driven joint for [t_ns, t_ns + period), from the state
        (``q_all``, ``v_all``) measured at ``measured_ns`` (default: ``t_ns``)."""
        if self.task is None:
            self.hold(q_all[self.index], t_ns)
        q_d, v_d, a_d = self.task.sample(max(self.task_time_s(t_ns), 0.0))
        self.last_desired = q_d  # the link's desired posture (a hold keeps it)
        if self.compensation is not None:  # the motor reference that puts the link on q_d
            dq, dv, da = self.compensation.offsets(q_all, q_d, v_d, a_d)
            q_d, v_d, a_d = q_d + dq, v_d + dv, a_d + da
        ff = None
        if self.mode == 'ctc':
            at_task_time = getattr(self.dynamics, 'at_task_time', None)
            if at_task_time is not None:  # a model that follows the task (on the ground)
                at_task_time(self.task, max(self.task_time_s(t_ns), 0.0))
            q_at, v_at = self._predicted_state(t_ns, q_all, v_all, measured_ns, q_d, v_d)
            ff = self._feedforward(q_at, v_at, q_d, v_d, a_d)
        sps = [Setpoint(t_ns, float(q_d[k]), float(v_d[k]), float(a_d[k]),
                        0.0 if ff is None else float(ff[k]), self.period_ns)
               for k in range(len(self.joints))]
        self._sent.append(sps)
        return sps

    def desired_at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The desired (q, q̇) of the driven joints at ``t_ns`` as the slaves track it: the
        newest set-point sent with a stamp at or before it, extrapolated with its
        acceleration (:meth:`Setpoint.desired_at`; None if none was sent)."""
        for sps in reversed(self._sent):
            if sps[0].stamp_ns <= t_ns:
                q, v, _a = zip(*(sp.desired_at(t_ns) for sp in sps))
                return np.array(q), np.array(v)
        return None

    def _predicted_state(self, t_ns, q_all, v_all, measured_ns, q_d, v_d):
        """The state at ``t_ns``: measured if it was measured then, else the desired state
        at ``t_ns`` plus the error measured at ``measured_ns``."""
        then = None if measured_ns is None or measured_ns >= t_ns else \
            self.desired_at(measured_ns)
        if then is None:
            return q_all, v_all
        q_at, v_at = np.array(q_all, float), np.array(v_all, float)
        q_at[self.index] += q_d - then[0]
        v_at[self.index] += v_d - then[1]
        return q_at, v_at

    def _feedforward(self, q_all, v_all, q_d, v_d, a_d) -> np.ndarray:
        """τ_ff,i = (M u)_i − m_i u_i + H_i + G_i at the measured state (driven joints)."""
        s, idx = self.servo, self.index
        u_all = np.zeros(len(self.robot.all_joints))
        u_all[idx] = a_d + s.kd * (v_d - v_all[idx]) + s.kp * (q_d - q_all[idx])
        tau = self.dynamics.inverse_dynamics(q_all, v_all, u_all)   # M u + H + G
        return tau[idx] - s.nominal_inertia_kg_m2 * u_all[idx]
