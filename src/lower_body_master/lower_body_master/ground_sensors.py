"""The ground sensors the master closes its walking loops on: the pelvis IMU and the two
foot wrenches (docs/walking.md), kept by stamp (no rclpy).

Which reading a tick uses: the one stamped one task period before the tick. The sim
publishes a step's IMU and wrenches right after its joint states, on other topics, so the
tick's own step may or may not have arrived when the tick runs; the readings of a whole task
period ago were published five lockstep round trips earlier, so they are there, and the run
is the same run after run. If one is missing all the same, the newest older reading is used
and :attr:`GroundSensors.late` counts it.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from lower_body_msgs_py.joints import LEGS

#: Readings kept per sensor (a 1 kHz stream: 50 ms).
KEEP = 50


@dataclass(frozen=True)
class GroundReading:
    """The IMU's pitch [rad] and pitch rate [rad/s] (planarized: the pelvis's rotation is
    a pitch), each sole's wrench (fx, fy, fz, τx, τy, τz) in its frame, their stamp; and the
    IMU's whole orientation (x, y, z, w: world from pelvis) and body rates [rad/s] (the
    free base's)."""

    stamp_ns: int
    pitch_rad: float
    pitch_rate_rad_s: float
    wrenches: dict
    orientation: tuple = (0.0, 0.0, 0.0, 1.0)
    angular_velocity: tuple = (0.0, 0.0, 0.0)


def pitch_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The pitch [rad] of a rotation about y (x, z ≈ 0 on the planarizer): Ry(θ)."""
    return 2.0 * math.atan2(y, w)


class GroundSensors:
    """The newest IMU and wrench readings by stamp, for ticks every ``period_ns``."""

    def __init__(self, period_ns: int):
        self.period_ns = int(period_ns)
        self._imu: deque[tuple[int, float, float]] = deque(maxlen=KEEP)
        self._wrench = {side: deque(maxlen=KEEP) for side in LEGS}
        self.late = 0  # ticks that used an older reading than the rule's

    def add_imu(self, stamp_ns: int, pitch_rad: float, pitch_rate_rad_s: float,
                orientation=(0.0, 0.0, 0.0, 1.0), angular_velocity=(0.0, 0.0, 0.0)) -> None:
        self._imu.append((stamp_ns, float(pitch_rad), float(pitch_rate_rad_s),
                          tuple(orientation), tuple(angular_velocity)))

    def add_wrench(self, side: str, stamp_ns: int, wrench: np.ndarray) -> None:
        self._wrench[side].append((stamp_ns, np.asarray(wrench, float)))

    def for_tick(self, tick_ns: int) -> GroundReading | None:
        """The readings for the tick at ``tick_ns`` (None before any reading)."""
        want = tick_ns - self.period_ns
        imu = _at(self._imu, want)
        wrenches = {side: _at(self._wrench[side], want) for side in LEGS}
        if imu is None or any(w is None for w in wrenches.values()):
            return None
        if imu[0] != want or any(w[0] != want for w in wrenches.values()):
            self.late += 1
        return GroundReading(want, imu[1], imu[2], {s: w[1] for s, w in wrenches.items()},
                             imu[3], imu[4])


def _at(readings: deque, stamp_ns: int):
    """The newest reading stamped at or before ``stamp_ns``, or None."""
    for reading in reversed(readings):
        if reading[0] <= stamp_ns:
            return reading
    return None
