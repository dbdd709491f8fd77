"""The sim's real-time step: the newest command of each driven joint, or its brake."""
from __future__ import annotations

from collections.abc import Container, Mapping, Sequence

import numpy as np


def newest_commands(joints: Sequence[str], index: Mapping[str, int], lost: Container[str],
                    latest: np.ndarray, latest_stamp: np.ndarray, braked: np.ndarray,
                    expected_ns: int, timeout_s: float) -> tuple[np.ndarray, int]:
    """(efforts, late): each driven joint's newest command, and how many were not for the
    step at ``expected_ns``. A joint with none yet, one older than ``timeout_s`` or a lost
    slave is marked in ``braked`` (in place), its effort left 0 for the brake."""
    efforts = np.zeros(len(latest))
    late = 0
    for joint in joints:
        i = index[joint]
        age_s = (expected_ns - latest_stamp[i]) * 1e-9
        if latest_stamp[i] != expected_ns:
            late += 1
        if latest_stamp[i] < 0 or age_s > timeout_s or joint in lost:
            braked[i] = True
        else:
            braked[i] = False
            efforts[i] = latest[i]
    return efforts, late
