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
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
from lower_body_msgs_py.joints import ALL_JOINTS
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


class Planner:
    """Set-points for the driven joints, task after task.

    ``joints`` are the driven joints; ``dynamics`` (a
    :class:`~lower_body_master.dynamics.RigidBodyDynamics` over :data:`ALL_JOINTS`) is needed
    for ``mode='ctc'`` only.
    """

    def __init__(self, joints: Sequence[str], mode: str, task_period_ns: int,
                 servo: ServoModel | None = None, dynamics=None):
        if mode == 'ctc' and (servo is None or dynamics is None):
            raise ValueError('ctc mode needs the servo model and the rigid-body dynamics')
        self.joints = tuple(joints)
        self.index = np.array([ALL_JOINTS.index(j) for j in self.joints])
        self.mode = mode
        self.period_ns = task_period_ns
        self.servo = servo
        self.dynamics = dynamics
        self.task: Task | None = None
        self.task_name = 'idle'
        self.task_start_ns = 0
        self.last_desired: np.ndarray | None = None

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

    def setpoints(self, t_ns: int, q_all: np.ndarray, v_all: np.ndarray) -> list[Setpoint]:
        """One set-point per driven joint for [t_ns, t_ns + period)."""
        if self.task is None:
            self.hold(q_all[self.index], t_ns)
        q_d, v_d, a_d = self.task.sample(max(self.task_time_s(t_ns), 0.0))
        self.last_desired = q_d
        ff = self._feedforward(q_all, v_all, q_d, v_d, a_d) if self.mode == 'ctc' else None
        return [Setpoint(t_ns, float(q_d[k]), float(v_d[k]), float(a_d[k]),
                         0.0 if ff is None else float(ff[k]), self.period_ns)
                for k in range(len(self.joints))]

    def _feedforward(self, q_all, v_all, q_d, v_d, a_d) -> np.ndarray:
        """τ_ff,i = (M u)_i − m_i u_i + H_i + G_i at the measured state (driven joints)."""
        s, idx = self.servo, self.index
        u_all = np.zeros(len(ALL_JOINTS))
        u_all[idx] = a_d + s.kd * (v_d - v_all[idx]) + s.kp * (q_d - q_all[idx])
        tau = self.dynamics.inverse_dynamics(q_all, v_all, u_all)   # M u + H + G
        return tau[idx] - s.nominal_inertia_kg_m2 * u_all[idx]
