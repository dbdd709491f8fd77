"""Property-based fuzzing of the slave's servo and of the message validators.

Everything goes through the real code a slave and the master run:
``lower_body_msgs_py.conversions.setpoint_from_msg`` on ``trajectory_msgs/JointTrajectory``
messages that went through CDR (serialised and deserialised as DDS delivers them), then
``lower_body_control.servo.JointServo`` (configured by ``servo_config(joint)``, i.e. the gains and
limits from the robot description) at 1 ms ticks with generated sensor readings; and
``lower_body_control.tasks.trajectory_from_msg`` on whole trajectories.

Properties (each checked on every tick / message):

* **no crash**: validators raise nothing but :class:`InvalidInputError`; the servo raises
  nothing at all;
* **validator = specification**: a set-point is accepted iff it names exactly this joint,
  has one point with one position and 0 or 1 velocity/acceleration/effort, all finite, and
  a validity (``time_from_start``) > 0 — an oracle written from the docstring decides, and an
  accepted message's values come through unchanged;
* **limits**: every command is finite with |effort| ≤ η·K_T·i_max (the actuator's peak),
  |current| ≤ i_max, |voltage| ≤ V; the desired position the servo uses lies within the soft
  position limits; over-speed brakes; a brake torque never pushes in the direction of motion;
* **a rejected set-point changes nothing**: a second servo fed only the set-points the oracle
  accepts (never seeing the rejected messages) produces bit-identical commands;
* **no torque spike**: between two consecutive tracking/holding ticks the command changes by
  at most what the PPD law's gains allow for the change of its (clamped) inputs
  (see :func:`_spike_bound`); and while holding, the held position does not move.

The generated inputs are counted (set-point messages + sensor readings + trajectories) and
the total asserted ≥ 10^5. ``derandomize=True`` makes every run (and CI) see the same inputs.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from builtin_interfaces.msg import Duration, Time
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from joint_slave.setpoints import SetpointBuffer
from lower_body_control.drive_train import motor_output
from lower_body_control.servo import (
    SANE_POSITION_RAD,
    SANE_VELOCITY_RAD_S,
    JointServo,
    ServoMode,
    servo_config,
)
from lower_body_control.tasks import (
    MAX_DURATION_S,
    MAX_POINTS,
    MIN_SEGMENT_S,
    trajectory_from_msg,
)
from lower_body_control.trajectory import JointSpaceTrajectory
from lower_body_description.limits import load_joint_limits
from lower_body_msgs_py.conversions import NS_PER_S, setpoint_from_msg
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS, leg_joints
from lower_body_msgs_py.rates import MAX_SETPOINT_VALIDITY_S
from lower_body_msgs_py.values import JointReading, Setpoint
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

TICK_NS = 1_000_000               # the 1 kHz servo cycle
T0_NS = 100 * NS_PER_S            # the fuzzed run starts at sim time 100 s
SERVO_EXAMPLES = int(os.environ.get('FUZZ_EXAMPLES', 1000))
TRAJECTORY_EXAMPLES = 500
MIN_TOTAL_INPUTS = 100_000
INT32 = (-2 ** 31, 2 ** 31 - 1)
UINT32 = (0, 2 ** 32 - 1)

#: A "sane" magnitude: what a master could send by mistake (a wrong unit, a sign, a jump).
SANE = 1e6
COUNTS = {'setpoints': 0, 'readings': 0, 'trajectories': 0, 'ticks': 0,
          'rejected_setpoints': 0, 'rejected_trajectories': 0}
TRAJ_STATS = {'accepted': 0, 'nonfinite_samples': 0, 'beyond_velocity_limit': 0}


@lru_cache(maxsize=None)
def _config(joint: str, mode: str):
    return servo_config(joint, mode)


@lru_cache(maxsize=None)
def _limits():
    return load_joint_limits()


# --- strategies -----------------------------------------------------------------------------

# The draws below build their strategies through these memoised constructors (and the
# composites are memoised too): hypothesis caches strategies itself, but its lookup per draw
# cost a third of the run. Same strategies, so the same (derandomised) inputs.
integers = lru_cache(maxsize=None)(st.integers)
floats = lru_cache(maxsize=None)(st.floats)
BOOLEANS = st.booleans()
NONFINITE = st.sampled_from([math.nan, math.inf, -math.inf])
WILD = st.floats(allow_nan=True, allow_infinity=True)
SPECIAL = st.sampled_from([math.nan, math.inf, -math.inf, 1.7976931348623157e308,
                           -1.7976931348623157e308, 5e-324, -0.0, 1e300, -1e300])
WILD_OR_SPECIAL = st.one_of(WILD, SPECIAL)


@lru_cache(maxsize=None)
@st.composite
def values(draw, extreme: bool):
    """A float for a set-point field: mostly plausible, sometimes huge or non-finite."""
    kind = draw(integers(0, 19))
    if kind < 16:
        return draw(floats(-5.0, 5.0))
    if kind < 18:
        return draw(floats(-SANE, SANE))
    if extreme:
        return draw(WILD_OR_SPECIAL)
    return draw(NONFINITE)


@dataclass(frozen=True)
class MsgSpec:
    """What the generator put into one set-point message (the oracle reads this)."""

    names: tuple[str, ...]
    points: tuple[dict, ...]            # each: positions, velocities, accelerations, effort
    stamp_offset_ns: int                # header stamp relative to the current tick
    validity: tuple[int, int]           # time_from_start (sec, nanosec) of the first point


def _point(draw, extreme: bool, clean: bool) -> dict:
    if clean:
        v = floats(-5.0, 5.0)
        return {'positions': [draw(v)],
                **{k: [draw(v)] if draw(BOOLEANS) else []
                   for k in ('velocities', 'accelerations', 'effort')}}
    lens = [1 if draw(integers(0, 3)) else draw(integers(0, 3)) for _ in range(4)]
    v = values(extreme)
    return {k: [draw(v) for _ in range(n)]
            for k, n in zip(('positions', 'velocities', 'accelerations', 'effort'), lens)}


@lru_cache(maxsize=None)
def _bad_names(joint: str):
    return st.lists(st.one_of(
        st.sampled_from(ALL_JOINTS), st.sampled_from(['', joint.upper(), joint + ' ']),
        st.text(st.characters(blacklist_categories=('Cs',)), max_size=12)), max_size=3)


@lru_cache(maxsize=None)
@st.composite
def msg_specs(draw, joint: str, extreme: bool) -> MsgSpec:
    """60 % well-formed set-points (the stream a healthy master sends, with jittered stamps
    and validities), 40 % with random faults in names, counts, values or validity."""
    clean = draw(integers(0, 9)) < 6
    if clean or draw(integers(0, 3)):
        names = (joint,)
    else:
        names = tuple(draw(_bad_names(joint)))
    n_points = 1 if clean or draw(integers(0, 3)) else draw(integers(0, 3))
    points = tuple(_point(draw, extreme, clean) for _ in range(n_points))
    kind = draw(integers(0, 9))
    if kind < 7:
        offset = 0
    elif kind < 9:
        offset = draw(integers(-300, 300)) * TICK_NS
    else:
        offset = draw(integers(-T0_NS, 3 * NS_PER_S))
    validity_kind = draw(integers(0, 9))
    if validity_kind < 7:
        validity = (0, 5_000_000)
    elif clean:
        validity = (draw(integers(0, 2)), draw(integers(1, 999_999_999)))
    elif validity_kind < 9 or not extreme:
        validity = (draw(integers(-2, 2)), draw(integers(0, 1_500_000_000)))
    else:
        validity = (draw(integers(*INT32)), draw(integers(*UINT32)))
    return MsgSpec(names, points, offset, validity)


@dataclass(frozen=True)
class StepSpec:
    """One master period: a set-point message, then ``ticks`` servo cycles."""

    msg: MsgSpec
    gap_ticks: int          # cycles skipped before this message (a silent master)
    ticks: int              # servo cycles after it
    q: float                # reading at the first cycle (rad), then integrated with v
    v: float
    fault: float | None     # replaces q or v of one cycle (sensor fault), if given
    enable: bool            # the master re-enables the servo (clears a latched brake)


GAPS = st.sampled_from([3, 50, 120, 350])


@lru_cache(maxsize=None)
@st.composite
def step_specs(draw, joint: str, extreme: bool) -> StepSpec:
    lim = _limits()[joint]
    gap = 0 if draw(integers(0, 9)) else draw(GAPS)
    q = draw(floats(lim.lower_rad - 0.3, lim.upper_rad + 0.3))
    v = draw(floats(-1.3 * lim.velocity_rad_s, 1.3 * lim.velocity_rad_s))
    fault = None
    if not draw(integers(0, 14)):
        fault = draw(WILD_OR_SPECIAL if extreme else NONFINITE)
    ticks = 5 if draw(integers(0, 3)) else draw(integers(1, 20))  # 1 kHz / 200 Hz
    return StepSpec(draw(msg_specs(joint, extreme)), gap, ticks, q, v, fault,
                    not draw(integers(0, 19)))


def scenarios(extreme: bool):
    """(joint, mode, steps): one slave's life of up to a few hundred milliseconds."""
    return st.sampled_from(ALL_JOINTS).flatmap(lambda j: st.tuples(
        st.just(j), st.sampled_from(['ppd', 'ctc']),
        st.lists(step_specs(j, extreme), min_size=8, max_size=30)))


# --- messages and the oracle ----------------------------------------------------------------

def _to_msg(spec: MsgSpec, now_ns: int) -> JointTrajectory:
    msg = JointTrajectory()
    stamp = now_ns + spec.stamp_offset_ns
    msg.header.stamp = Time(sec=min(max(stamp // NS_PER_S, INT32[0]), INT32[1]),
                            nanosec=stamp % NS_PER_S)
    msg.joint_names = list(spec.names)
    for k, p in enumerate(spec.points):
        point = JointTrajectoryPoint(positions=p['positions'], velocities=p['velocities'],
                                     accelerations=p['accelerations'], effort=p['effort'])
        if k == 0:
            point.time_from_start = Duration(sec=spec.validity[0], nanosec=spec.validity[1])
        msg.points.append(point)
    # What a subscriber receives: the message through CDR.
    return deserialize_message(serialize_message(msg), JointTrajectory)


def _stamp_ns(t) -> int:
    return t.sec * NS_PER_S + t.nanosec


def oracle(spec: MsgSpec, joint: str, msg: JointTrajectory) -> Setpoint | None:
    """The set-point the specification says this message is, or None (to be rejected)."""
    if spec.names != (joint,) or len(spec.points) != 1:
        return None
    p = spec.points[0]
    if len(p['positions']) != 1 or any(len(p[k]) > 1 for k in
                                       ('velocities', 'accelerations', 'effort')):
        return None
    fields = [p['positions'][0]] + [p[k][0] if p[k] else 0.0
                                    for k in ('velocities', 'accelerations', 'effort')]
    if not all(math.isfinite(x) for x in fields):
        return None
    validity = spec.validity[0] * NS_PER_S + spec.validity[1]
    if not 0 < validity <= MAX_SETPOINT_VALIDITY_S * NS_PER_S:  # at most 0.1 s
        return None
    return Setpoint(_stamp_ns(msg.header.stamp), *fields, validity)


# --- the per-tick checks --------------------------------------------------------------------

@dataclass(frozen=True)
class Tick:
    """What the checks remember of one tick."""

    reading: JointReading
    setpoint: Setpoint | None
    mode: ServoMode
    effort: float
    q_desired: float


def _q_min(cfg) -> float:
    return cfg.limits.lower_rad + cfg.position_margin_rad


def _q_max(cfg) -> float:
    return cfg.limits.upper_rad - cfg.position_margin_rad


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _desired_ranges(cfg, servo: JointServo, tick: Tick):
    """Possible clamped (v_d, a_d) intervals and feed-forward of a TRACK/HOLD tick.

    TRACK: the set-point's quadratic extrapolation clamped to ±v_max, ±a_max; at a position
    limit the servo also zeroes a component pointing out of the range, so the interval spans
    0. HOLD: zero.
    """
    if tick.mode is ServoMode.HOLD:
        return (0.0, 0.0), (0.0, 0.0), 0.0
    _q, v_raw, a_raw = tick.setpoint.desired_at(tick.reading.stamp_ns)
    v_max, a_max = cfg.limits.velocity_rad_s, cfg.max_acceleration_rad_s2
    v = _clip(v_raw, -v_max, v_max) if not math.isnan(v_raw) else 0.0
    a = _clip(a_raw, -a_max, a_max)
    at_limit = tick.q_desired <= _q_min(cfg) + 1e-12 or tick.q_desired >= _q_max(cfg) - 1e-12
    vr = (min(v, 0.0), max(v, 0.0)) if at_limit else (v, v)
    ar = (min(a, 0.0), max(a, 0.0)) if at_limit else (a, a)
    ff = tick.setpoint.feedforward_nm if cfg.use_feedforward else 0.0
    return vr, ar, ff


def _span(r1: tuple[float, float], r2: tuple[float, float]) -> float:
    """Largest distance between a point of interval r1 and a point of interval r2."""
    return max(abs(r2[1] - r1[0]), abs(r1[1] - r2[0]))


def _spike_bound(cfg, servo: JointServo, prev: Tick, cur: Tick) -> float:
    """The largest command change the PPD law allows between two TRACK/HOLD ticks.

    Link side the requested torque is (``ppd_torque`` times η, with J = η² I_eff,
    B = η² B_eff)::

        τ = J·(a_d + K_d (v_d − v) + K_p (q_d − q)) + B·v + τ_ff

    so |Δτ| ≤ J·(|Δa_d| + K_d |Δv_d| + K_d |Δv| + K_p |Δ(q_d − q)|) + B·|Δv| + |Δτ_ff|,
    with the clamped desired values (q_d checked separately against its clamp). The driver
    (``motor_output``) clamps the current to ±i_max and into the voltage window
    [(−V − K_b η v)/R_a, (V − K_b η v)/R_a]: clamps are 1-Lipschitz in the value and in the
    bounds, so |Δτ_out| ≤ |Δτ| + η² K_T K_b |Δv| / R_a.
    """
    act = cfg.actuator
    eta = act.gear_ratio
    j_link = eta ** 2 * cfg.inertia_actuator_kg_m2
    b_link = eta ** 2 * cfg.damping_actuator_nm_s_rad
    kp, kd = cfg.gains.kp, cfg.gains.kd
    vr1, ar1, ff1 = _desired_ranges(cfg, servo, prev)
    vr2, ar2, ff2 = _desired_ranges(cfg, servo, cur)
    dv = abs(cur.reading.velocity_rad_s - prev.reading.velocity_rad_s)
    de = abs((cur.q_desired - cur.reading.position_rad)
             - (prev.q_desired - prev.reading.position_rad))
    request = (j_link * (_span(ar1, ar2) + kd * _span(vr1, vr2) + kd * dv + kp * de)
               + b_link * dv + abs(ff2 - ff1))
    emf = eta ** 2 * act.torque_constant_nm_a * act.back_emf_v_s_rad * dv \
        / act.armature_resistance_ohm
    return request + emf + 1e-9 * act.peak_torque_nm


def _brake_law(cfg, q: float, v: float, brake_position: float | None) -> float:
    """The documented brake (``JointServo._brake``): τ = −b q̇ (− k (q − q_engage) when
    latched), through the motor driver's limits."""
    tau = -cfg.brake_damping_nm_s_rad * v
    if brake_position is not None:
        tau -= getattr(cfg, 'brake_stiffness_nm_rad', 0.0) * (q - brake_position)
    eta = cfg.actuator.gear_ratio
    return motor_output(cfg.actuator, tau / eta, eta * v).torque_link_nm


def check_tick(cfg, servo: JointServo, out, reading: JointReading, sp: Setpoint | None,
               prev: Tick | None, brake_position: float | None) -> Tick:
    """Every per-tick property; returns what the next tick's checks need."""
    act, lim = cfg.actuator, cfg.limits
    cmd, state, mode = out.command, out.state, out.mode
    effort = cmd.effort_nm
    assert cmd.stamp_ns == reading.stamp_ns
    assert math.isfinite(effort) and abs(effort) <= act.peak_torque_nm * (1 + 1e-12), effort
    assert math.isfinite(state.current_a) and math.isfinite(state.voltage_v)
    assert abs(state.current_a) <= act.current_limit_a * (1 + 1e-12), state.current_a
    assert abs(state.voltage_v) <= act.voltage_limit_v * (1 + 1e-12), state.voltage_v
    assert state.effort_nm == effort
    q, v = reading.position_rad, reading.velocity_rad_s
    if mode is ServoMode.OFF:
        assert effort == 0.0
    finite = math.isfinite(q) and math.isfinite(v)
    if finite and abs(v) > lim.velocity_rad_s and servo.energised:
        assert mode in (ServoMode.BRAKE, ServoMode.LATCHED), (v, mode)
    sane = finite and abs(q) <= SANE_POSITION_RAD and abs(v) <= SANE_VELOCITY_RAD_S
    if not sane:  # no joint sensor reads this: a sensor fault gets no torque at all
        assert mode is ServoMode.BRAKE and effort == 0.0, (q, v, mode, effort)
    if mode is ServoMode.BRAKE and math.isfinite(v):
        assert effort * v <= 0.0, (effort, v)  # a damped stop never pushes along the motion
        if sane:
            assert effort == _brake_law(cfg, q, v, None), (effort, q, v)
    if mode is ServoMode.LATCHED and finite:
        # The latched brake is a damper plus a holding spring to where it engaged.
        assert effort == _brake_law(cfg, q, v, brake_position), (effort, q, v, brake_position)
    tracking = finite and mode in (ServoMode.TRACK, ServoMode.HOLD)
    q_d = q + state.error_rad if tracking else math.nan
    if tracking and abs(q) < 10.0:
        assert _q_min(cfg) - 1e-9 <= q_d <= _q_max(cfg) + 1e-9, (q_d, mode)
        if mode is ServoMode.TRACK:
            q_raw = sp.desired_at(reading.stamp_ns)[0]
            assert math.isclose(q_d, _clip(q_raw, _q_min(cfg), _q_max(cfg)),
                                rel_tol=1e-12, abs_tol=1e-9), (q_d, q_raw)
    tick = Tick(reading, sp, mode, effort, q_d)
    if prev is not None and tracking and prev.mode in (ServoMode.TRACK, ServoMode.HOLD) \
            and abs(q) < 10.0 and math.isfinite(prev.q_desired) \
            and abs(prev.reading.position_rad) < 10.0:
        if mode is ServoMode.HOLD and prev.mode is ServoMode.HOLD:
            assert abs(q_d - prev.q_desired) <= 1e-9, 'the held position moved'
        bound = _spike_bound(cfg, servo, prev, tick)
        assert abs(effort - prev.effort) <= bound, (prev.effort, effort, bound, prev, tick)
    return tick


# --- the servo scenario ---------------------------------------------------------------------

def run_scenario(joint: str, mode: str, steps: list[StepSpec]) -> None:
    """Feed one scenario through the validator and two servos (see the module doc)."""
    cfg = _config(joint, mode)
    servo, reference = JointServo(cfg), JointServo(cfg)
    queue, ref_queue = SetpointBuffer(), SetpointBuffer()
    last_tick = -1
    now = T0_NS
    prev: Tick | None = None
    brake_position: float | None = None
    for step in steps:
        now += step.gap_ticks * TICK_NS
        if step.gap_ticks:
            prev = None  # not consecutive
        msg = _to_msg(step.msg, now)
        expected = oracle(step.msg, joint, msg)
        COUNTS['setpoints'] += 1
        try:
            sp = setpoint_from_msg(msg, joint)
        except InvalidInputError:
            sp = None
            COUNTS['rejected_setpoints'] += 1
        assert (sp is None) == (expected is None), (step.msg, sp, expected)
        if sp is not None:
            assert sp == expected
            queue.offer(sp, last_tick)
            ref_queue.offer(expected, last_tick)
        if step.enable:
            servo.enable()
            reference.enable()
            prev = None  # re-enabling re-captures the hold position (by design)
            brake_position = None
        q, v = step.q, step.v
        for k in range(step.ticks):
            qk, vk = q + v * k * TICK_NS * 1e-9, v
            if step.fault is not None and k == step.ticks // 2:
                if step.ticks % 2:
                    qk = step.fault
                else:
                    vk = step.fault
            reading = JointReading(now, qk, vk, 0.0)
            COUNTS['readings'] += 1
            current = queue.at(now)
            out = servo.update(reading, current)
            ref_out = reference.update(reading, ref_queue.at(now))
            assert (out.command.effort_nm, out.mode) == (ref_out.command.effort_nm,
                                                         ref_out.mode)
            if out.mode is ServoMode.LATCHED and brake_position is None \
                    and math.isfinite(qk) and math.isfinite(vk):
                brake_position = qk  # where the latched brake engaged
            prev = check_tick(cfg, servo, out, reading, current, prev, brake_position)
            COUNTS['ticks'] += 1
            last_tick = now
            now += TICK_NS


SERVO_SETTINGS = settings(max_examples=SERVO_EXAMPLES, derandomize=True, deadline=None,
                          database=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow,
                                                 HealthCheck.data_too_large])


@given(scenarios(extreme=False))
@SERVO_SETTINGS
def _servo_property(scenario) -> None:
    run_scenario(*scenario)


@given(scenarios(extreme=True))
@settings(SERVO_SETTINGS, max_examples=300, phases=(Phase.generate,))  # fail fast, no shrink
def _servo_property_extreme(scenario) -> None:
    run_scenario(*scenario)


# --- whole trajectories (master) ------------------------------------------------------------

DRIVEN = leg_joints('right')


DRIVEN_NAMES = st.lists(st.sampled_from(DRIVEN), min_size=1, max_size=5, unique=True)
ANY_NAMES = st.one_of(
    st.lists(st.sampled_from(DRIVEN), min_size=1, max_size=5, unique=True),
    st.lists(st.one_of(st.sampled_from(ALL_JOINTS), st.text(max_size=8)), max_size=4))


@st.composite
def trajectory_msgs(draw):
    """Half well-formed trajectories (driven joints, increasing times, positions within the
    limits, bounded velocities/accelerations), half with random faults anywhere."""
    lim = _limits()
    clean = draw(BOOLEANS)
    if clean:
        names = draw(DRIVEN_NAMES)
    else:
        names = draw(ANY_NAMES)
    n = len(names)
    msg = JointTrajectory()
    msg.joint_names = list(names)
    t_ns = 0

    def vals(kind: str) -> list[float]:
        size = n if clean or draw(integers(0, 9)) else draw(integers(0, n + 1))
        out = []
        for i in range(size):
            name = names[i] if i < n else None
            if name in lim and (clean or draw(integers(0, 4))):
                bound = {'velocities': lim[name].velocity_rad_s, 'accelerations': 50.0}
                out.append(draw(floats(lim[name].lower_rad, lim[name].upper_rad)
                                if kind == 'positions' else
                                floats(-bound[kind], bound[kind])))
            else:
                out.append(draw(values(extreme=True)))
        return out

    for _ in range(draw(integers(1 if clean else 0, 5))):
        if clean or draw(integers(0, 9)):
            t_ns += draw(integers(1 if not clean else 50_000_000, 2 * NS_PER_S))
            sec, nsec = t_ns // NS_PER_S, t_ns % NS_PER_S
        else:
            sec, nsec = draw(integers(*INT32)), draw(integers(*UINT32))
        point = JointTrajectoryPoint(
            positions=vals('positions'),
            velocities=vals('velocities') if draw(BOOLEANS) else [],
            accelerations=vals('accelerations') if draw(BOOLEANS) else [])
        point.time_from_start = Duration(sec=sec, nanosec=nsec)
        msg.points.append(point)
    return deserialize_message(serialize_message(msg), JointTrajectory)


def trajectory_oracle(msg: JointTrajectory, limits) -> bool:
    """Accepted iff: distinct driven names, 1 to MAX_POINTS points, consistent lengths, finite
    values, positions within the joint limits, times strictly increasing from > 0 by at least
    MIN_SEGMENT_S and at most MAX_DURATION_S."""
    names = list(msg.joint_names)
    if not names or len(set(names)) != len(names) or any(n not in DRIVEN for n in names):
        return False
    if not msg.points or len(msg.points) > MAX_POINTS:
        return False
    t_prev, ns_prev = 0.0, 0
    for p in msg.points:
        if len(p.positions) != len(names):
            return False
        if any(len(s) not in (0, len(names)) for s in (p.velocities, p.accelerations)):
            return False
        t = _stamp_ns(p.time_from_start) * 1e-9
        if not t > t_prev or t > MAX_DURATION_S:
            return False
        if _stamp_ns(p.time_from_start) - ns_prev < round(MIN_SEGMENT_S * 1e9):
            return False
        t_prev, ns_prev = t, _stamp_ns(p.time_from_start)
        for name, x in zip(names, p.positions):
            if not (math.isfinite(x) and limits[name].lower_rad <= x <= limits[name].upper_rad):
                return False
    v_given = all(len(p.velocities) == len(names) for p in msg.points)
    a_given = all(len(p.accelerations) == len(names) for p in msg.points)
    for given_, key in ((v_given, 'velocities'), (a_given, 'accelerations')):
        if given_ and not all(math.isfinite(x) for p in msg.points for x in getattr(p, key)):
            return False
    return _within_velocity_limits(msg, names, limits, v_given, a_given)


def _within_velocity_limits(msg, names, limits, v_given, a_given) -> bool:
    """... and the planned quintic motion stays within every velocity limit. The plan itself
    comes from the trajectory library (checked against its closed forms in
    test_trajectory.py); what is specified here is the accept/reject rule."""
    current = {j: 0.5 * (limits[j].lower_rad + limits[j].upper_rad) for j in DRIVEN}
    times = [0.0] + [_stamp_ns(p.time_from_start) * 1e-9 for p in msg.points]
    rows = [[current[j] for j in DRIVEN]]
    for p in msg.points:
        row = list(rows[-1])
        for name, x in zip(names, p.positions):
            row[DRIVEN.index(name)] = x
        rows.append(row)

    def column(key):
        out = [[0.0] * len(DRIVEN)]
        for p in msg.points:
            row = [0.0] * len(DRIVEN)
            for name, x in zip(names, getattr(p, key)):
                row[DRIVEN.index(name)] = x
            out.append(row)
        return out

    traj = JointSpaceTrajectory.from_waypoints(
        DRIVEN, times, rows, column('velocities') if v_given else None,
        column('accelerations') if a_given else None)
    return all(tr.peak_velocity() <= limits[j].velocity_rad_s
               for tr, j in zip(traj.trajectories, DRIVEN))


def check_trajectory(msg: JointTrajectory) -> tuple[bool, bool]:
    """Validate one trajectory; returns (accepted, samples finite)."""
    limits = _limits()
    current = np.array([0.5 * (limits[j].lower_rad + limits[j].upper_rad) for j in DRIVEN])
    COUNTS['trajectories'] += 1
    expected = trajectory_oracle(msg, limits)
    try:
        traj = trajectory_from_msg(msg, DRIVEN, current, limits)
    except InvalidInputError:
        COUNTS['rejected_trajectories'] += 1
        assert not expected, 'a trajectory the specification accepts was rejected'
        return False, True
    assert expected, 'a trajectory the specification rejects was accepted'
    # It starts where the joints are and passes through every waypoint.
    q0 = traj.sample(0.0)[0]
    assert np.allclose(q0, current)
    names = list(msg.joint_names)
    cols = [DRIVEN.index(n) for n in names]
    with np.errstate(all='ignore'):
        # Rounding of a quintic over a segment of length T grows like eps·(|v| T + |a| T²).
        # (v, a: the knot values the builder chose or was given.)
        t_end = traj.end_time
        scale = max([1.0] + [float(np.max(np.abs(tr.velocities))) * t_end
                             + float(np.max(np.abs(tr.accelerations))) * t_end ** 2
                             for tr in traj.trajectories])
        for p in msg.points:
            t = _stamp_ns(p.time_from_start) * 1e-9
            q = traj.sample(t)[0]
            assert np.allclose(q[cols], p.positions, rtol=0.0, atol=1e-12 * scale)
        times = np.linspace(0.0, traj.end_time, 50)
        q, v, a = traj.sample(times)
    finite = bool(np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a)))
    v_lim = np.array([limits[j].velocity_rad_s for j in DRIVEN])
    if finite and np.any(np.abs(v) > v_lim):
        TRAJ_STATS['beyond_velocity_limit'] += 1
    return True, finite



@given(trajectory_msgs())
@settings(max_examples=TRAJECTORY_EXAMPLES, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
def _trajectory_property(msg) -> None:
    accepted, finite = check_trajectory(msg)
    TRAJ_STATS['accepted'] += accepted
    TRAJ_STATS['nonfinite_samples'] += accepted and not finite
    assert finite, 'an accepted trajectory samples to NaN/inf (the slaves would reject it)'


# --- the tests ------------------------------------------------------------------------------

def test_fuzz_servo_and_validators_with_at_least_1e5_inputs():
    """Set-points (plausible, huge up to 1e6, NaN/inf, malformed) and readings (incl.
    faults) through the validator and the servo, then trajectories through the master's
    validator: no crash, no command beyond the limits, no spike; ≥ 10^5 inputs."""
    for table in (COUNTS, TRAJ_STATS):
        for key in table:
            table[key] = 0
    _servo_property()
    _trajectory_property()
    total = COUNTS['setpoints'] + COUNTS['readings'] + COUNTS['trajectories']
    print(f'fuzz inputs: {COUNTS} -> total {total}; trajectories {TRAJ_STATS}')
    assert COUNTS['rejected_setpoints'] > 0.1 * COUNTS['setpoints']  # the bad ones are there
    assert COUNTS['setpoints'] - COUNTS['rejected_setpoints'] > 0.5 * COUNTS['setpoints']
    assert total >= MIN_TOTAL_INPUTS, total


def test_fuzz_servo_with_extreme_finite_values():
    """The same properties with the full float range (1e308, subnormals) in every field,
    validities up to 2^31 s and absurd finite readings."""
    _servo_property_extreme()


def _servo(joint: str = 'right_knee_pitch') -> JointServo:
    return JointServo(_config(joint, 'ppd'))


def test_servo_survives_a_setpoint_whose_extrapolation_overflows():
    """A finite set-point valid for 10 s (longer than the validator accepts: the servo must
    not rely on it) whose quadratic hold q + v·τ + a·τ²/2 is inf − inf = NaN two seconds
    later: the servo must not raise."""
    sp = Setpoint(T0_NS, 0.5, 1.7e308, -1.7e308, 0.0, 10 * NS_PER_S)
    out = _servo().update(JointReading(T0_NS + 2 * NS_PER_S, 0.5, 0.0), sp)
    assert math.isfinite(out.command.effort_nm)


def test_servo_survives_an_absurd_finite_position_reading():
    """|q| = 5e302 rad is finite, but η·q·K_p overflows inside ppd_torque."""
    sp = Setpoint(T0_NS, 0.5)
    out = _servo().update(JointReading(T0_NS, 5e302, 0.0), sp)
    assert math.isfinite(out.command.effort_nm) and out.mode is not ServoMode.TRACK


def test_servo_survives_an_absurd_finite_velocity_reading():
    """|q̇| = 1.8e306 rad/s is finite (so not a "sensor fault"), over-speed brakes, but the
    motor speed η·q̇ overflows to inf inside motor_output."""
    sp = Setpoint(T0_NS, 0.5)
    out = _servo().update(JointReading(T0_NS, 0.5, 1.8e306), sp)
    assert math.isfinite(out.command.effort_nm)
