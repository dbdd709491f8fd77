"""One joint's servo tick: set-point -> PPD law -> motor model -> limited effort command.

This is the slave's whole control logic, free of ROS:
``command = servo.update(reading, setpoint)``. The node only moves messages.

Coordinates: the PPD law runs in actuator coordinates (θ_a = η θ, paper Eq. 25-35); the
command leaving the slave is the link-side torque η·τ_a after the DC motor's current and
voltage limits (Eq. 21-24).

Safety, whatever the set-point says:

* desired position is clamped into [lower + margin, upper − margin] of the URDF limits;
* desired velocity is clamped to ± the URDF velocity limit, desired acceleration to a bound;
* current and voltage are limited by the motor model (the driver cannot do more);
* if the measured velocity exceeds the limit, the servo brakes (damped stop) until it is back;
* no set-point yet -> hold the first measured position; stale set-point -> hold, then brake.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from lower_body_control.drive_train import effective_damping, effective_inertia, motor_output
from lower_body_control.gain_design import design_gains
from lower_body_control.ppd import ServoGains, ppd_torque
from lower_body_description.actuators import ActuatorParams, load_actuators
from lower_body_description.limits import JointLimits, load_joint_limits
from lower_body_msgs_py.joints import PAPER, Robot
from lower_body_msgs_py.values import EffortCommand, JointReading, ServoState, Setpoint


class ServoMode(enum.IntEnum):
    """What the servo is doing; reported in :class:`ServoState.servo_mode`."""

    OFF = 0      # not energised (lifecycle not configured/activated): zero torque
    TRACK = 1    # following fresh set-points
    HOLD = 2     # holding the last valid position (no set-point yet, or set-points stale)
    BRAKE = 3    # damped stop: torque opposes velocity only (over-speed: until back in range)
    LATCHED = 4  # damped stop after a watchdog or deactivation, until enable()


#: Readings beyond these cannot come from a working joint sensor: treated as a sensor fault.
SANE_POSITION_RAD = 100.0
SANE_VELOCITY_RAD_S = 1000.0
#: The brakes' defaults, the slave's and the sim's alike: link-side damping [N·m·s/rad] and
#: holding stiffness about where the brake engaged [N·m/rad] (a spring-applied brake).
BRAKE_DAMPING_NM_S_RAD = 20.0
BRAKE_STIFFNESS_NM_RAD = 1000.0


@dataclass(frozen=True, slots=True)
class ServoConfig:
    """Everything one joint's servo needs, validated once at start-up."""

    joint: str
    actuator: ActuatorParams
    limits: JointLimits
    gains: ServoGains
    use_feedforward: bool = False          # 'ctc' mode: add the master's feed-forward share
    position_margin_rad: float = 0.02      # soft margin inside the URDF position limits
    max_acceleration_rad_s2: float = 200.0 # bound on the desired acceleration accepted
    hold_timeout_s: float = 0.1            # set-point older than this -> hold
    brake_timeout_s: float = 0.3           # ... older than this -> damped brake
    brake_damping_nm_s_rad: float = BRAKE_DAMPING_NM_S_RAD
    brake_stiffness_nm_rad: float = BRAKE_STIFFNESS_NM_RAD

    @property
    def inertia_actuator_kg_m2(self) -> float:
        """I_eff = I_a + M/η² at the nominal link inertia (Eq. 20)."""
        return effective_inertia(self.actuator, self.actuator.link_inertia_nominal_kg_m2)

    @property
    def damping_actuator_nm_s_rad(self) -> float:
        """B_eff = B_a + B/η² (Eq. 20)."""
        return effective_damping(self.actuator)


def servo_config(joint: str, mode: str = 'ppd', natural_frequency_rad_s: float = 0.0,
                 damping_ratio: float = 1.0, robot: Robot = PAPER,
                 **overrides) -> ServoConfig:
    """The servo configuration of ``joint`` from the robot description.

    ``natural_frequency_rad_s`` = 0 takes the designed ω_n (half the lowest structural
    resonance, Eq. 37); ``damping_ratio`` defaults to critical damping (Eq. 35).
    """
    actuator = load_actuators(joints=[joint])[joint]
    limits = load_joint_limits(robot=robot)[robot.check_joint(joint)]
    omega_n = natural_frequency_rad_s or design_gains(actuator, zeta=damping_ratio).omega_n
    gains = ServoGains(kp=omega_n ** 2, kd=2.0 * damping_ratio * omega_n)
    return ServoConfig(joint=joint, actuator=actuator, limits=limits, gains=gains,
                       use_feedforward=(mode == 'ctc'), **overrides)


@dataclass(slots=True)  # per servo tick: not frozen (lower_body_msgs_py.values)
class ServoOutput:
    """One tick's result: the command for the actuator and the report for the master."""

    command: EffortCommand
    state: ServoState
    mode: ServoMode


class ServoFlags:
    """What a servo remembers between ticks besides its configuration: energised, latched
    (and why), the position it holds and the one its brake engaged at.

    A plain object by default; a slave hands :class:`JointServo` its own object with these
    fields instead (its compiled tick reads them there, typed), so that they live in one
    place."""

    __slots__ = ('energised', 'latched', 'latch_reason', 'hold_position', 'brake_position')

    def __init__(self):
        self.energised = True
        self.latched = False
        self.latch_reason = ''
        self.hold_position: float | None = None
        self.brake_position: float | None = None


class JointServo:
    """The servo of one joint. Call :meth:`update` once per servo cycle.

    ``flags`` holds its state between ticks (:class:`ServoFlags`, or any object with those
    fields); a new :class:`ServoFlags` by default."""

    def __init__(self, config: ServoConfig, flags=None):
        self.config = config
        self._eta = config.actuator.gear_ratio
        self._i_eff = config.inertia_actuator_kg_m2
        self._b_eff = config.damping_actuator_nm_s_rad
        lim = config.limits
        self._q_min = lim.lower_rad + config.position_margin_rad
        self._q_max = lim.upper_rad - config.position_margin_rad
        self._v_max = lim.velocity_rad_s
        self.flags = ServoFlags() if flags is None else flags

    @property
    def energised(self) -> bool:
        return self.flags.energised

    @energised.setter
    def energised(self, value: bool) -> None:
        self.flags.energised = value

    @property
    def latched(self) -> bool:
        return self.flags.latched

    @property
    def latch_reason(self) -> str:
        return self.flags.latch_reason

    # --- lifecycle -------------------------------------------------------------------------

    def enable(self) -> None:
        """Energise and clear a latched brake (lifecycle activate)."""
        f = self.flags
        f.energised, f.latched, f.latch_reason = True, False, ''
        f.hold_position = None
        f.brake_position = None

    def brake(self, reason: str) -> None:
        """Latch the damped brake until :meth:`enable` (lifecycle deactivate, watchdog)."""
        f = self.flags
        if not f.latched:
            f.latched, f.latch_reason = True, reason

    # --- the tick --------------------------------------------------------------------------

    def update(self, reading: JointReading, setpoint: Setpoint | None) -> ServoOutput:
        """Compute the command for the step at ``reading.stamp_ns``.

        ``setpoint`` is the newest valid set-point at or before the reading's time, or None.
        """
        t = reading.stamp_ns
        q, v = reading.position_rad, reading.velocity_rad_s
        if not (abs(q) <= SANE_POSITION_RAD and abs(v) <= SANE_VELOCITY_RAD_S):
            return self._sensor_fault(t, q, v)
        mode = self._mode_for(t, setpoint, v)
        flags = self.flags
        if mode is ServoMode.OFF:
            return self._output(t, q, v, 0.0, 0.0, mode)
        if mode in (ServoMode.BRAKE, ServoMode.LATCHED):
            return self._brake(t, q, v, mode)
        if mode is ServoMode.TRACK:
            q_d, v_d, a_d = setpoint.desired_at(t)
            ff = setpoint.feedforward_nm if self.config.use_feedforward else 0.0
            flags.hold_position = None
        else:  # HOLD
            if flags.hold_position is None:
                flags.hold_position = q if setpoint is None else setpoint.desired_at(t)[0]
            q_d, v_d, a_d, ff = flags.hold_position, 0.0, 0.0, 0.0
        if not (math.isfinite(q_d) and math.isfinite(v_d) and math.isfinite(a_d)
                and math.isfinite(ff)):  # e.g. a set-point extrapolated far beyond its validity
            hold = flags.hold_position
            q_d, v_d, a_d, ff = hold if hold is not None else q, 0.0, 0.0, 0.0
            flags.hold_position, mode = q_d, ServoMode.HOLD
        q_d, v_d, a_d = self._limit_desired(q_d, v_d, a_d)
        peak = self.config.actuator.peak_torque_nm
        ff = min(max(ff, -peak), peak)
        tau_a = ppd_torque(self.config.gains, self._i_eff, self._b_eff,
                           self._eta * q_d, self._eta * v_d, self._eta * a_d,
                           self._eta * q, self._eta * v,
                           feedforward_actuator_nm=ff / self._eta)
        return self._output(t, q, v, tau_a, q_d - q, mode)

    def _sensor_fault(self, t: int, q: float, v: float) -> ServoOutput:
        """A reading no joint can produce (NaN, inf, absurd): no torque, reported as BRAKE."""
        state = ServoState(t, q, v, 0.0, 0.0, 0.0, 0.0, False, int(ServoMode.BRAKE))
        return ServoOutput(EffortCommand(t, 0.0), state, ServoMode.BRAKE)

    # --- pieces ----------------------------------------------------------------------------

    def _mode_for(self, t_ns: int, setpoint: Setpoint | None, v: float) -> ServoMode:
        flags = self.flags
        if not flags.energised:
            return ServoMode.OFF
        if flags.latched:
            return ServoMode.LATCHED
        if abs(v) > self._v_max:
            return ServoMode.BRAKE
        if setpoint is None:
            return ServoMode.HOLD
        age_ns = t_ns - setpoint.expires_ns  # in integer ns: a tick at a timeout is not past it
        if age_ns > round(self.config.brake_timeout_s * 1e9):
            self.brake(f'no fresh set-point for {age_ns * 1e-9:.3f} s')
            return ServoMode.LATCHED
        if age_ns > round(self.config.hold_timeout_s * 1e9):
            return ServoMode.HOLD
        return ServoMode.TRACK

    def _limit_desired(self, q_d: float, v_d: float, a_d: float) -> tuple[float, float, float]:
        """Clamp the desired motion into the joint's soft limits."""
        if q_d <= self._q_min:
            q_d, v_d, a_d = self._q_min, max(v_d, 0.0), max(a_d, 0.0)
        elif q_d >= self._q_max:
            q_d, v_d, a_d = self._q_max, min(v_d, 0.0), min(a_d, 0.0)
        v_d = min(max(v_d, -self._v_max), self._v_max)
        a_max = self.config.max_acceleration_rad_s2
        return q_d, v_d, min(max(a_d, -a_max), a_max)

    def _brake(self, t: int, q: float, v: float, mode: ServoMode) -> ServoOutput:
        """Damped stop that also holds: τ = −b·q̇ − k·(q − q_engage), through the motor limits.

        It emulates a spring-applied holding brake engaging: the joint is damped to rest and
        kept near where the brake engaged (gravity cannot let it sag away), unlike a purely
        viscous stop; the over-speed brake (not latched) is damping only.
        """
        c = self.config
        tau = -c.brake_damping_nm_s_rad * v
        flags = self.flags
        if mode is ServoMode.LATCHED:
            if flags.brake_position is None:
                flags.brake_position = q
            tau -= c.brake_stiffness_nm_rad * (q - flags.brake_position)
        flags.hold_position = None
        return self._output(t, q, v, tau / self._eta, 0.0, mode)

    def _output(self, t: int, q: float, v: float, tau_a_request: float, error: float,
                mode: ServoMode) -> ServoOutput:
        if mode is ServoMode.OFF or not math.isfinite(v):
            effort, current, voltage, saturated = 0.0, 0.0, 0.0, False
        else:
            out = motor_output(self.config.actuator, tau_a_request, self._eta * v)
            effort, current, voltage = out.torque_link_nm, out.current_a, out.voltage_v
            saturated = out.current_limited or out.voltage_limited
        state = ServoState(t, q, v, effort, error, current, voltage, saturated, int(mode))
        return ServoOutput(EffortCommand(t, effort), state, mode)
