"""Named tasks and trajectories received on the topic, turned into planner tasks."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from lower_body_control.gait import GaitTask
from lower_body_control.trajectory import JointSpaceTrajectory, paper_experiment
from lower_body_description.limits import JointLimits
from lower_body_msgs_py.conversions import stamp_ns
from lower_body_msgs_py.errors import InvalidInputError
from trajectory_msgs.msg import JointTrajectory

#: Most points one JointTrajectory may carry. The master builds the plan inside its
#: callback, in time linear in the points (measured: about 25 µs per point for the right leg,
#: 40 µs for both legs), so 1000 points keep that callback within one 50 ms liveliness lease of
#: the real-time stack. They are 5 s of waypoints at the 200 Hz task rate, or 100 s at 10 Hz:
#: more than a motion planner sends. A longer motion is sent as several trajectories.
MAX_POINTS = 1000
#: Latest time_from_start accepted [s]. One hour is longer than any one motion of the legs; a
#: later time is a unit mistake (ns given as s) or garbage, e.g. sec = 2^31 - 1.
MAX_DURATION_S = 3600.0
#: Shortest time between consecutive waypoints (the first from the start) [s]: one 1 kHz servo
#: tick, the sim's step. A shorter segment lies between two ticks, so no drive could follow it.
MIN_SEGMENT_S = 0.001
_MIN_SEGMENT_NS = round(MIN_SEGMENT_S * 1e9)  # compared in integer ns: no rounding at the bound


def make_task(name: str, settings, q_all: np.ndarray | None):
    """The task called ``name`` for the driven joints, or None for 'hold'/'none'."""
    if name == 'paper':
        return paper_experiment(joints=settings.joints, duration_s=settings.duration_s)
    if name == 'ground_walk':
        from lower_body_control.ground_walk import GroundWalkTask
        return GroundWalkTask(settings.joints, settings.ground_walk)
    if name in ('walk', 'turn'):
        turns = (settings.turn_time_s,) if name == 'turn' else ()
        return GaitTask(settings.joints, settings.gait, limits=settings.limits,
                        turn_times_s=turns)
    return None


def trajectory_from_msg(msg: JointTrajectory, driven: Sequence[str], current: np.ndarray,
                        limits: dict[str, JointLimits]):
    """A quintic multi-segment trajectory of the driven joints from a JointTrajectory.

    It starts at the current desired positions (so nothing jumps); joints the message
    does not name keep their position. Rejects (InvalidInputError) unknown or undriven
    joints, duplicate names, wrong array lengths, non-finite values, times that do not
    strictly increase, more than :data:`MAX_POINTS` points, times beyond
    :data:`MAX_DURATION_S`, waypoints closer than :data:`MIN_SEGMENT_S`, positions outside
    the joint limits and motion beyond a joint's velocity limit. It raises nothing else.
    """
    names = list(msg.joint_names)
    if not names or len(set(names)) != len(names):
        raise InvalidInputError(f'joint_names must be distinct and non-empty, got {names}')
    foreign = [n for n in names if n not in driven]
    if foreign:
        raise InvalidInputError(f'joints {foreign} are not driven by this master ({driven})')
    if not msg.points:
        raise InvalidInputError('trajectory has no points')
    if len(msg.points) > MAX_POINTS:  # before anything is built from them
        raise InvalidInputError(f'trajectory has {len(msg.points)} points, more than '
                                f'MAX_POINTS = {MAX_POINTS}: send it in parts')
    cols = [list(driven).index(n) for n in names]
    times, positions, velocities, accelerations = [0.0], [np.array(current, float)], [], []
    v_given = all(len(p.velocities) == len(names) for p in msg.points)
    a_given = all(len(p.accelerations) == len(names) for p in msg.points)
    prev_ns = 0
    for k, p in enumerate(msg.points):
        if len(p.positions) != len(names):
            raise InvalidInputError(f'point {k} has {len(p.positions)} positions for '
                                    f'{len(names)} joints')
        for what, seq in (('velocities', p.velocities), ('accelerations', p.accelerations)):
            if len(seq) not in (0, len(names)):
                raise InvalidInputError(f'point {k} has {len(seq)} {what} for {len(names)} '
                                        'joints')
        t_ns = stamp_ns(p.time_from_start)
        t = t_ns * 1e-9
        if not t > times[-1]:
            raise InvalidInputError(f'point {k}: time_from_start {t:.3f} s does not increase')
        if t > MAX_DURATION_S:
            raise InvalidInputError(f'point {k}: time_from_start {t:.3f} s is beyond '
                                    f'MAX_DURATION_S = {MAX_DURATION_S:.0f} s')
        if t_ns - prev_ns < _MIN_SEGMENT_NS:
            raise InvalidInputError(
                f'point {k}: {(t_ns - prev_ns) * 1e-6:.6f} ms after the previous waypoint, '
                f'shorter than MIN_SEGMENT_S = {MIN_SEGMENT_S * 1e3:.0f} ms')
        prev_ns = t_ns
        row = positions[-1].copy()
        for c, name, value in zip(cols, names, p.positions):
            lim = limits[name]
            if not math.isfinite(value) or not lim.lower_rad <= value <= lim.upper_rad:
                raise InvalidInputError(f'point {k}: {name} = {value} outside '
                                        f'[{lim.lower_rad}, {lim.upper_rad}] rad')
            row[c] = value
        times.append(t)
        positions.append(row)
        if v_given:
            velocities.append(_expand(p.velocities, cols, len(driven), k, 'velocities'))
        if a_given:
            accelerations.append(_expand(p.accelerations, cols, len(driven), k, 'accelerations'))
    zeros = np.zeros(len(driven))
    with np.errstate(all='ignore'):  # huge given velocities overflow: rejected just below
        traj = JointSpaceTrajectory.from_waypoints(
            list(driven), np.array(times), np.array(positions),
            np.array([zeros] + velocities) if v_given else None,
            np.array([zeros] + accelerations) if a_given else None)
    _check_velocity(traj, driven, limits)
    return traj


def _check_velocity(traj, driven: Sequence[str], limits: dict[str, JointLimits]) -> None:
    """Reject a plan whose quintic segments would exceed a joint's velocity limit: the exact
    peak of every segment (its ends and stationary points), however short the segment."""
    for name, tr in zip(driven, traj.trajectories):
        peak = tr.peak_velocity()
        if not peak <= limits[name].velocity_rad_s:  # NaN or inf (an overflow) too
            raise InvalidInputError(f'{name} would move at {peak:.2f} rad/s, beyond its limit '
                                    f'{limits[name].velocity_rad_s:.2f} rad/s: slow the '
                                    'trajectory down')


def _expand(values, cols, n, k, what) -> np.ndarray:
    row = np.zeros(n)
    for c, value in zip(cols, values):
        if not math.isfinite(value):
            raise InvalidInputError(f'point {k}: non-finite {what}')
        row[c] = value
    return row
