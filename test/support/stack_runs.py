"""Shared helpers of the stack tests: run the graph, read what it recorded, the PPD bound."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.launcher import Launcher, LogLines
from lower_body_bringup.report import read_joint_states, read_recording
from lower_body_bringup.stack import StackSpec
from lower_body_control.dynamics import RigidBodyDynamics
from lower_body_control.servo import servo_config
from lower_body_control.trajectory import paper_experiment
from lower_body_msgs_py.joints import ALL_JOINTS


def run_inprocess_recorded(tmp: Path, name: str, **spec_args):
    """Run a StackSpec in this process with a recorder; return (recording, joint states)."""
    path = tmp / f'{name}.mcap'
    run_inprocess(StackSpec(record=str(path), **spec_args), timeout_s=300)
    return read_recording(path), read_joint_states(path)


def run_launcher_recorded(tmp: Path, name: str, **spec_args):
    """The same through the launcher (one process per node); also returns the children and
    the error lines the nodes logged."""
    path = tmp / f'{name}.mcap'
    errors = LogLines()
    launcher = Launcher(StackSpec(record=str(path), **spec_args), quiet=True, log=errors)
    launcher.start()
    code = launcher.wait(timeout_s=300)
    return code, launcher.children, read_recording(path), read_joint_states(path), errors


def first_difference(t, q_a, v_a, q_b, v_b) -> str:
    """Where two runs' joint states first differ (for a failed determinism check)."""
    differs = np.flatnonzero(np.any(q_a != q_b, axis=1) | np.any(v_a != v_b, axis=1))
    if not len(differs):
        return 'no difference'
    k = differs[0]
    joints = [ALL_JOINTS[i] for i in np.flatnonzero((q_a[k] != q_b[k]) | (v_a[k] != v_b[k]))]
    return (f'first difference at step {k} (t = {t[k]:.3f} s) in {joints}: '
            f'|Δq| max {np.max(np.abs(q_a[k] - q_b[k])):.3g} rad; '
            f'{len(differs)} of {len(t)} steps differ')


def ppd_disturbance_bound(joints, duration_s: float, samples: int = 1001
                          ) -> dict[str, tuple[float, float]]:
    """The PPD tracking-error bound from the gains, along the paper trajectory.

    The slave's model portion is τ = (m + η²I_a)·u + (B + η²B_a)·q̇ with the constant nominal
    inertia m; the plant is (M(q) + η²I_a)·q̈ + (B + η²B_a)·q̇ + H + G = τ. Subtracting,
    ë + Kd ė + Kp e = d'/(m + η²I_a) with d' = [M q̈ + H + G]_i − m·q̈_i (Eq. 17-19, the
    coupling the PPD ignores). For ζ = 1 the impulse response t·e^{−ω t} is positive with
    area 1/Kp, so |e| ≤ max|d'| / ((m + η²I_a)·Kp), and for slowly varying d' the bound is
    reached: the error rides at the quasi-static value.

    Second term: between two 200 Hz set-points the slave extrapolates the desired motion with
    a constant acceleration, so its feed-forward acceleration is off by up to
    |jerk|·T_task; through the same loop that adds |jerk|_max·T_task/Kp. For the quintic,
    |jerk|_max = 60·Δq/T³ (at the ends).

    Returns joint -> (quasi-static bound, set-point hold term) [rad].
    """
    task_period_s = 0.005
    traj = paper_experiment(joints, duration_s)
    dyn = RigidBodyDynamics.from_urdf()
    idx = [ALL_JOINTS.index(j) for j in joints]
    qd, vd, ad = traj.sample(np.linspace(0.0, duration_s, samples))
    cfg = {j: servo_config(j) for j in joints}
    worst = dict.fromkeys(joints, 0.0)
    q, v, a = np.zeros(len(ALL_JOINTS)), np.zeros(len(ALL_JOINTS)), np.zeros(len(ALL_JOINTS))
    for k in range(samples):
        q[idx], v[idx], a[idx] = qd[k], vd[k], ad[k]
        tau = dyn.inverse_dynamics(q, v, a)
        for i, j in enumerate(joints):
            act = cfg[j].actuator
            m = act.link_inertia_nominal_kg_m2
            d = tau[idx[i]] - m * ad[k, i]
            worst[j] = max(worst[j], abs(d) / ((m + act.reflected_inertia_kg_m2)
                                               * cfg[j].gains.kp))
    jerk = {j: 60 * abs(traj.end_positions[i] - traj.start_positions[i]) / duration_s ** 3
            for i, j in enumerate(joints)}
    return {j: (worst[j], jerk[j] * task_period_s / cfg[j].gains.kp) for j in joints}


def encoder_step(joint: str) -> float:
    """Position resolution of the joint's motor encoder behind its gear [rad]."""
    act = servo_config(joint).actuator
    return 2 * np.pi / (act.encoder_counts_per_rev * act.gear_ratio)
