"""The static sag of the flexible joints: what gravity deflects each spring by, in closed
form (docs/flexible-links.md).

With the encoder on the motor side the servo puts θ_m on q_d; the link hangs below it by
the spring's deflection θ_m − q = τ_s/k, and at rest (or in a slow motion) τ_s is the
gravity torque τ_g(q) that holds the link. So the link-side error is the motor-side error
plus τ_g(q)/k, which no gain of a collocated servo removes: a static effect of the spring's
stiffness, not a resonance.
"""
from __future__ import annotations

import numpy as np
from lower_body_msgs_py.joints import ALL_JOINTS


def gravity_torque(q: np.ndarray) -> np.ndarray:
    """τ_g(q) [N·m] of every joint (Pinocchio, the fixed-base robot, no rotor), one row per
    row of ``q`` (``ALL_JOINTS`` columns)."""
    from lower_body_description.robot_model import build_pinocchio_model, import_pinocchio

    pin = import_pinocchio()
    model, data = build_pinocchio_model()
    q = np.atleast_2d(np.asarray(q, float))
    return np.array([pin.computeGeneralizedGravity(model, data, row) for row in q])


def gravity_sag(joints, link_rad: np.ndarray, stiffness_nm_rad: np.ndarray,
                every: int = 1) -> np.ndarray:
    """τ_g(q)/k [rad] of ``joints`` at the link postures ``link_rad`` (rows: steps, columns:
    ``joints``; the other joints at 0), every ``every``-th row; ``stiffness_nm_rad`` in
    ``ALL_JOINTS`` order."""
    cols = [ALL_JOINTS.index(j) for j in joints]
    q = np.zeros((len(link_rad[::every]), len(ALL_JOINTS)))
    q[:, cols] = link_rad[::every]
    return gravity_torque(q)[:, cols] / np.asarray(stiffness_nm_rad, float)[cols]


#: Fixed-point iterations of :func:`link_desired`: each shrinks the error by |∂g/∂q|/k,
#: below 1e-3 here (the ankle's 0.12/167), so three leave it far below 1e-12 rad.
LINK_DESIRED_ITERATIONS = 3


def link_desired(joints, reference_rad: np.ndarray, stiffness_nm_rad: np.ndarray) -> np.ndarray:
    """The link's desired posture q_d behind a sag-compensated motor reference
    θ_d = q_d + g(q_d)/k (the master's ``link_compensation: sag``), solved by fixed-point
    iteration q_d = θ_d − g(q_d)/k; rows, columns and ``stiffness_nm_rad`` as in
    :func:`gravity_sag`."""
    reference = np.asarray(reference_rad, float)
    q = reference.copy()
    for _ in range(LINK_DESIRED_ITERATIONS):
        q = reference - gravity_sag(joints, q, stiffness_nm_rad)
    return q
