"""The master's trajectory input is bounded: ``trajectory_from_msg`` raises
InvalidInputError, and nothing else (no MemoryError, ValueError, ZeroDivisionError,
OverflowError), on any JointTrajectory as DDS delivers it (through CDR); what it accepts
keeps every stated limit (points, duration, shortest segment, velocity, exactly).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from builtin_interfaces.msg import Duration
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lower_body_control import tasks
from lower_body_description.limits import load_joint_limits
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS, leg_joints
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

DRIVEN = leg_joints('right')
LIMITS = load_joint_limits()
INT32, UINT32 = (-2 ** 31, 2 ** 31 - 1), (0, 2 ** 32 - 1)

#: Time steps between points [ns]: around the shortest segment, ordinary, huge, backwards.
STEPS_NS = st.one_of(st.integers(0, 3_000_000), st.integers(1_000_000, 2_000_000_000),
                     st.integers(-10 ** 9, 10 ** 18))
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
# The draws build their strategies through memoised constructors (and the composite is
# memoised too): the same strategies hypothesis would return from its own cache, whose
# per-draw lookup was most of the test's time; the (derandomised) inputs stay the same.
integers = lru_cache(maxsize=None)(st.integers)
floats = lru_cache(maxsize=None)(st.floats)
BOOLEANS = st.booleans()
DRIVEN_NAMES = st.lists(st.sampled_from(DRIVEN), min_size=1, max_size=5, unique=True)
ANY_NAMES = st.lists(st.one_of(st.sampled_from(ALL_JOINTS), st.text(max_size=6)), max_size=3)


@lru_cache(maxsize=None)
@st.composite
def numbers(draw, joint: str | None, kind: str, clean: bool) -> float:
    """In range when ``clean`` (so messages get through to the plan), else mostly."""
    if joint in LIMITS and (clean or draw(integers(0, 5))):
        lim = LIMITS[joint]
        if kind == 'positions':
            mid = 0.5 * (lim.lower_rad + lim.upper_rad)
            return draw(floats(lim.lower_rad, lim.upper_rad) if draw(BOOLEANS)
                        else floats(mid - 0.05, mid + 0.05))
        return draw(floats(-2 * lim.velocity_rad_s, 2 * lim.velocity_rad_s)
                    if kind == 'velocities' else floats(-1e4, 1e4))
    return draw(ANY_FLOAT)


@st.composite
def trajectories(draw) -> JointTrajectory:
    """Half well-formed (driven joints, values in range, steps of 1 ms to 2 s), half with
    faults anywhere; some as long as allowed, or one point longer (repeated points)."""
    clean = draw(BOOLEANS)
    names = draw(DRIVEN_NAMES if clean or draw(BOOLEANS) else ANY_NAMES)
    msg = JointTrajectory(joint_names=list(names))
    n_points = draw(st.one_of(st.integers(1 if clean else 0, 6), st.sampled_from(
        [tasks.MAX_POINTS, tasks.MAX_POINTS + 1])))
    drawn = min(n_points, 6)  # a long message repeats its drawn points, shifted in time
    kinds = {k: draw(BOOLEANS) for k in ('velocities', 'accelerations')}
    t_ns, pattern = 0, []
    for _ in range(drawn):
        if clean:
            t_ns += draw(integers(1_000_000, 2_000_000_000))
            sec, nsec = divmod(t_ns, 1_000_000_000)
        elif draw(integers(0, 9)):
            t_ns += draw(STEPS_NS)
            sec, nsec = divmod(t_ns, 1_000_000_000)
            sec = min(max(sec, INT32[0]), INT32[1])
        else:
            sec, nsec = draw(integers(*INT32)), draw(integers(*UINT32))
        size = (len(names) if clean or draw(integers(0, 9))
                else draw(integers(0, len(names) + 1)))
        point = {'sec': sec, 'nsec': nsec}
        for kind in ('positions', 'velocities', 'accelerations'):
            if kind == 'positions' or kinds[kind]:
                point[kind] = [draw(numbers(names[i] if i < len(names) else None, kind,
                                            clean)) for i in range(size)]
        pattern.append(point)
    block_s = max(0, t_ns) // 1_000_000_000 + 1
    for k in range(n_points):
        p = pattern[k % drawn]
        point = JointTrajectoryPoint(positions=p['positions'],
                                     velocities=p.get('velocities', []),
                                     accelerations=p.get('accelerations', []))
        sec = min(max(p['sec'] + (k // drawn) * block_s, INT32[0]), INT32[1])
        point.time_from_start = Duration(sec=sec, nanosec=p['nsec'])
        msg.points.append(point)
    return deserialize_message(serialize_message(msg), JointTrajectory)


@given(trajectories())
@settings(max_examples=300, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
def test_trajectory_from_msg_raises_only_invalid_input_and_keeps_its_limits(msg):
    current = np.array([0.5 * (LIMITS[j].lower_rad + LIMITS[j].upper_rad) for j in DRIVEN])
    try:
        traj = tasks.trajectory_from_msg(msg, DRIVEN, current, LIMITS)
    except InvalidInputError as err:
        assert str(err)
        return
    assert 1 <= len(msg.points) <= tasks.MAX_POINTS
    times = traj.trajectories[0].times
    assert times[-1] <= tasks.MAX_DURATION_S
    assert np.all(np.round(np.diff(times) * 1e9) >= tasks.MIN_SEGMENT_S * 1e9)
    for joint, tr in zip(DRIVEN, traj.trajectories):
        v_peak, a_peak = tr.peaks()
        assert v_peak <= LIMITS[joint].velocity_rad_s and math.isfinite(a_peak)
    q, v, a = traj.sample(np.linspace(0.0, traj.end_time, 201))
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))
