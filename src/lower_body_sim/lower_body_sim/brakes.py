"""The sim's watchdog brake: the joint of a lost or silent slave is damped and held where
the brake engaged, never left with its last torque."""
from __future__ import annotations

import numpy as np


def brake_torque(i: int, brake_at: np.ndarray, q: np.ndarray, v: np.ndarray,
                 damping: float, stiffness: float) -> float:
    """The brake's torque on joint i (−b·q̇ − k·(q − q_engaged)); the first call after it
    engaged notes where (``brake_at``, NaN while released)."""
    if np.isnan(brake_at[i]):
        brake_at[i] = q[i]
    return -damping * v[i] - stiffness * (q[i] - brake_at[i])


def apply_brakes(efforts: np.ndarray, braked: np.ndarray, brake_at: np.ndarray,
                 q: np.ndarray, v: np.ndarray, damping: float, stiffness: float) -> None:
    """The braked joints' commands replaced by their brake's torque (in place); a released
    brake forgets where it engaged."""
    if braked.any():
        brake_at[~braked] = np.nan
        for i in np.flatnonzero(braked):
            efforts[i] = brake_torque(i, brake_at, q, v, damping, stiffness)
    else:  # the loop's case: nothing braked
        brake_at.fill(np.nan)
