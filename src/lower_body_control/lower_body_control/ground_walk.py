"""The walk on the ground as a planner task: the walking pattern turned into the joints'
(q, q̇, q̈) by the legs' inverse kinematics (docs/walking.md), for the paper's robot (ten
joints, W1 on the planarizer) or the ``ankle_roll`` one (twelve, W2 free in 3-D).

**Timing** from the gait's: one step every half gait period (the CPG's 0.8 s gives 0.4 s
per step), the feet in anti-phase (:mod:`.walking.footsteps`).

**Pattern**: the footsteps, the CoM by ZMP preview control (Kajita et al., ICRA 2003) and
the swing feet (:class:`.walking.pattern.WalkingPattern`); on the planarizer
``lateral=False`` (no sway: the boom holds the pelvis's lateral motion).

**Joints**: at every sample of the pattern (its grid is the master's task period), the
legs' angles that put the soles on their targets and the whole robot's CoM on the
pattern's, the pelvis level and in the heading
(:meth:`.walking.leg_ik.LegIk.solve_com`, warm-started from the sample before). The
pattern is known in full before the walk starts, so the IK of all of it is solved once,
when the task is built (about 1 ms per sample in Python: 2 s for a 20-step walk), and a
tick only reads the table: the master keeps its 5-ms tick. q̇ and q̈ are the central
differences of the solved angles on that grid (errors O(T²)); between grid points a
quintic Hermite interpolation of (q, q̇, q̈) keeps the set-points C².

**Clock shifts** (:meth:`GroundWalkTask.shift`): the pattern may be delayed or advanced
while walking (the CPG's phase reset at touchdown): the task then samples the pattern at
τ = t − δ(t), each change of δ blended in with a quintic smoothstep, so the set-points stay
C²; the remaining footsteps move in time with it.

**CoM correction** (:attr:`GroundWalkTask.com_offset`, a stabiliser's): an offset added to
the pattern's CoM; while it is not zero each sample's IK is solved again, warm-started
around the table's solution (a few Broyden iterations); q̇ and q̈ stay the table's.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from lower_body_control.gait import smoothstep5
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import LEGS, ROBOTS, robot_named

#: The CoM is solved to this [m] at every sample (the IK's own tolerance is 1e-9 m).
COM_TOLERANCE_M = 1e-7


@dataclass(frozen=True)
class GroundWalkParams:
    """A straight walk on the ground (SI units). ``gait_period_s``: the CPG's period (two
    steps); ``n_steps``: steps of ``step_length_m`` before the closing step that brings the
    feet side by side; ``lateral``: the CoM sways over the stance foot (free 3-D walking) or
    stays on the midline (the planarizer); ``dt_s``: the pattern's grid (the master's task
    period); ``settle_s``: how long the pattern runs on after the closing step (the CoM
    comes to rest); ``robot``: the robot's name (``lower_body_msgs_py.joints.ROBOTS``);
    ``turn_rad``: a change of heading spread over ``turn_steps`` steps from step
    ``turn_first_step`` on (0 steps: over the whole walk; the hip yaws turn the legs)."""

    gait_period_s: float = 0.8
    n_steps: int = 20
    step_length_m: float = 0.10
    double_support_fraction: float = 0.2
    clearance_m: float = 0.04
    lateral: bool = False
    start_hold_s: float = 1.0
    settle_s: float = 0.5
    dt_s: float = 0.005
    robot: str = 'paper'
    turn_rad: float = 0.0
    turn_first_step: int = 1
    turn_steps: int = 0

    def __post_init__(self) -> None:
        numbers = (self.gait_period_s, self.step_length_m, self.double_support_fraction,
                   self.clearance_m, self.start_hold_s, self.settle_s, self.dt_s,
                   self.turn_rad)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in numbers):
            raise InvalidInputError(f'bad ground-walk parameters: every number must be '
                                    f'finite, got {self}')
        checks = [
            (isinstance(self.n_steps, int) and 1 <= self.n_steps <= 1000,
             f'n_steps an integer in [1, 1000] (got {self.n_steps!r})'),
            (0.0 < self.dt_s <= 0.02, f'dt_s in (0, 0.02] s (got {self.dt_s})'),
            (self.gait_period_s >= 40 * self.dt_s,
             f'gait_period_s at least 40 task periods (got {self.gait_period_s} s)'),
            (0.0 <= self.step_length_m <= 0.3,
             f'step_length_m in [0, 0.3] m (got {self.step_length_m})'),
            (0.05 <= self.double_support_fraction <= 0.5,
             f'double_support_fraction in [0.05, 0.5] (got {self.double_support_fraction})'),
            (0.0 <= self.clearance_m <= 0.1,
             f'clearance_m in [0, 0.1] m (got {self.clearance_m})'),
            (self.start_hold_s >= 0.5,
             f'start_hold_s >= 0.5 s: the preview starts the CoM before the ZMP '
             f'(got {self.start_hold_s})'),
            (self.settle_s >= 0.0, f'settle_s >= 0 s (got {self.settle_s})'),
            (self.robot in ROBOTS, f'robot one of {tuple(ROBOTS)} (got {self.robot!r})'),
            (abs(self.turn_rad) <= math.pi, f'|turn_rad| <= pi (got {self.turn_rad})'),
            (isinstance(self.turn_first_step, int) and self.turn_first_step >= 1
             and isinstance(self.turn_steps, int) and self.turn_steps >= 0,
             'turn_first_step >= 1 and turn_steps >= 0, integers'),
        ]
        bad = [why for ok, why in checks if not ok]
        if bad:
            raise InvalidInputError('bad ground-walk parameters: need ' + '; '.join(bad))

    @property
    def step_period_s(self) -> float:
        """Half the gait period: the legs in anti-phase."""
        return 0.5 * self.gait_period_s


@dataclass(frozen=True)
class WalkTable:
    """The solved walk on the pattern's grid ``t_s`` (n,): the joints' ``q``, ``v``, ``a``
    (n, joints) [rad, rad/s, rad/s²] (the robot's ``all_joints`` order), the pelvis origin
    ``pelvis_m`` (n, 3) in the pattern's world, its velocity and acceleration (central
    differences), and the pattern itself."""

    t_s: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    pelvis_m: np.ndarray
    pelvis_v: np.ndarray
    pelvis_a: np.ndarray
    pattern: object = field(repr=False)


def _pattern(params: GroundWalkParams):
    from lower_body_control.walking.footsteps import FootstepParams, plan_footsteps
    from lower_body_control.walking.pattern import WalkingPattern
    from lower_body_control.walking.standing import standing_geometry
    from lower_body_control.walking.zmp_preview import PreviewController, PreviewParams

    robot = robot_named(params.robot)
    geometry = standing_geometry(robot=robot)
    steps = FootstepParams(step_length_m=params.step_length_m,
                           step_width_m=geometry.hip_spacing_m,
                           step_period_s=params.step_period_s,
                           double_support_fraction=params.double_support_fraction,
                           n_steps=params.n_steps, start_hold_s=params.start_hold_s,
                           turn_rad=params.turn_rad, turn_first_step=params.turn_first_step,
                           turn_steps=params.turn_steps)
    # the soles start where the standing posture has them, the pelvis near x = 0
    sole_x = float(geometry.sole_in_pelvis_m['right'][0])
    plan = plan_footsteps(steps, start_x_m=sole_x)
    preview = PreviewController(PreviewParams(geometry.com_height_m, dt_s=params.dt_s))
    return WalkingPattern(plan, preview, clearance_m=params.clearance_m,
                          settle_s=params.settle_s, lateral=params.lateral), geometry


def _solve(ik, pattern, t_s: float, q: np.ndarray, guess: np.ndarray):
    """The IK of the pattern at ``t_s`` from the guess (q, pelvis position)."""
    from lower_body_control.walking.leg_ik import sole_pose
    from lower_body_description.robot_model import import_pinocchio

    pin = import_pinocchio()
    s = pattern.sample(t_s)
    soles = {side: sole_pose(*s.soles[side].pose) for side in LEGS}
    pelvis, q, legs = ik.solve_com(s.com, pin.utils.rotate('z', s.heading_rad), soles, q,
                                   guess)
    missed = [f'{side}: error {np.abs(leg.error).max():.2e}, at limit {list(leg.at_limit)}'
              for side, leg in legs.items() if not leg.reached]
    com_miss = float(np.abs(pelvis.act(ik.com_in_pelvis(q)) - s.com).max())
    if missed or com_miss > COM_TOLERANCE_M:
        raise InvalidInputError(f'the walk is beyond the legs at t = {t_s:.3f} s ('
                                f'{"; ".join(missed) or "the CoM missed by %.2e m" % com_miss}'
                                '): shorten the steps or lower the clearance')
    return pelvis.translation.copy(), q


def start_posture(params: GroundWalkParams) -> np.ndarray:
    """The angles [rad] the walk starts from (its first sample; the sim's initial posture):
    the standing posture with the CoM over the soles' midpoint. Cheap: one IK."""
    from lower_body_control.walking.leg_ik import LegIk
    from lower_body_control.walking.standing import standing_posture

    robot = robot_named(params.robot)
    pattern, geometry = _pattern(params)
    ik = LegIk(robot=robot)
    com0 = pattern.sample(0.0).com
    _, q = _solve(ik, pattern, 0.0, standing_posture(robot=robot),
                  com0 - geometry.com_in_pelvis_m)
    return q


@functools.lru_cache(maxsize=4)
def walk_table(params: GroundWalkParams) -> WalkTable:
    """The IK of the whole pattern of ``params`` (cached: the same walk is solved once per
    process). InvalidInputError if a sample is beyond the legs' reach or limits, or a
    joint's velocity beyond its limit."""
    from lower_body_control.walking.leg_ik import LegIk
    from lower_body_control.walking.standing import standing_posture
    from lower_body_description.limits import load_joint_limits

    robot = robot_named(params.robot)
    pattern, geometry = _pattern(params)
    ik = LegIk(robot=robot)
    t = pattern.t_s
    q_all = np.empty((len(t), len(robot.all_joints)))
    pelvis = np.empty((len(t), 3))
    q = standing_posture(robot=robot)
    guess = pattern.sample(0.0).com - geometry.com_in_pelvis_m
    for k, t_k in enumerate(t):
        guess, q = _solve(ik, pattern, float(t_k), q, guess)
        q_all[k], pelvis[k] = q, guess
    v, a = _differences(q_all, params.dt_s)
    pelvis_v, pelvis_a = _differences(pelvis, params.dt_s)
    limits = load_joint_limits(robot=robot)
    for j, name in enumerate(robot.all_joints):
        peak = float(np.abs(v[:, j]).max())
        if peak > limits[name].velocity_rad_s:
            raise InvalidInputError(f'the walk needs {peak:.2f} rad/s at {name}, above its '
                                    f'limit {limits[name].velocity_rad_s} rad/s: shorten the '
                                    'steps or lengthen the gait period')
    for arr in (q_all, v, a, pelvis, pelvis_v, pelvis_a):
        arr.setflags(write=False)
    return WalkTable(t, q_all, v, a, pelvis, pelvis_v, pelvis_a, pattern)


def _differences(x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Central first and second differences of the rows of ``x`` (0 at both ends: the
    walk starts and ends at rest)."""
    v, a = np.zeros_like(x), np.zeros_like(x)
    v[1:-1] = (x[2:] - x[:-2]) / (2 * h)
    a[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / (h * h)
    return v, a


def _hermite5(h: float, y0, v0, a0, y1, v1, a1, s: float):
    """The quintic with (y, y', y'') = (y0, v0, a0) at 0 and (y1, v1, a1) at h, at s·h:
    its value, first and second derivative."""
    d = y1 - y0
    c3 = (20 * d - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h * h) / (2 * h ** 3)
    c4 = (-30 * d + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h * h) / (2 * h ** 4)
    c5 = (12 * d - 6 * (v1 + v0) * h - (a0 - a1) * h * h) / (2 * h ** 5)
    x = s * h
    y = y0 + x * (v0 + x * (a0 / 2 + x * (c3 + x * (c4 + x * c5))))
    dy = v0 + x * (a0 + x * (3 * c3 + x * (4 * c4 + x * 5 * c5)))
    ddy = a0 + x * (6 * c3 + x * (12 * c4 + x * 20 * c5))
    return y, dy, ddy


@dataclass(frozen=True)
class ClockShift:
    """δ goes from ``before_s`` to ``after_s`` over [``start_s``, ``start_s`` +
    ``blend_s``] (task time), a quintic smoothstep."""

    start_s: float
    blend_s: float
    before_s: float
    after_s: float

    def sample(self, t_s: float) -> tuple[float, float, float]:
        s, ds, dds = smoothstep5((t_s - self.start_s) / self.blend_s)
        d = self.after_s - self.before_s
        return self.before_s + d * s, d * ds / self.blend_s, d * dds / self.blend_s ** 2


class GroundWalkTask:
    """The walk of :class:`GroundWalkParams` for the driven ``joints`` (both legs: every joint
    of the robot; planner Task protocol: ``end_time``, ``sample``). Building it solves the
    IK of the whole walk (:func:`walk_table`, cached)."""

    def __init__(self, joints: Sequence[str], params: GroundWalkParams | None = None):
        self.params = params or GroundWalkParams()
        self.robot = robot = robot_named(self.params.robot)
        self.joints = tuple(joints)
        if sorted(self.joints) != sorted(robot.all_joints):
            raise InvalidInputError(f'the ground walk drives both legs, all of '
                                    f'{robot.all_joints}; got {list(self.joints)}')
        self._cols = np.array([robot.index(j) for j in self.joints])
        self.table = walk_table(self.params)
        self.pattern = self.table.pattern
        self.shifts: list[ClockShift] = []
        self.end_time = float(self.table.t_s[-1])
        #: A correction [m] (x, y) added to the pattern's CoM from now on (a stabiliser's):
        #: while it is not zero, each sample's IK is solved again around the table's.
        self.com_offset = np.zeros(2)
        self._ik = None
        self._last = None  # (pattern sample index, corrected q): the warm start

    # --- the pattern's clock ------------------------------------------------------------------

    def delay(self, t_s: float) -> tuple[float, float, float]:
        """(δ, δ̇, δ̈) at task time ``t_s``: the pattern is sampled at t − δ."""
        for shift in reversed(self.shifts):
            if t_s >= shift.start_s:
                return shift.sample(t_s)
        return 0.0, 0.0, 0.0

    def pattern_time(self, t_s: float) -> float:
        """The pattern's time at task time ``t_s``."""
        return t_s - self.delay(t_s)[0]

    def shift(self, t_s: float, delay_s: float, blend_s: float) -> float:
        """Blend the pattern's delay to ``delay_s`` over ``blend_s``, from task time ``t_s``
        or, if the last blend is still under way then, from its end (so δ stays C²); the
        task's end moves with it. Returns when the blend starts. Refused if it would change
        the pattern clock's rate by half or more."""
        if not (math.isfinite(t_s) and math.isfinite(delay_s) and math.isfinite(blend_s)
                and blend_s > 0):
            raise InvalidInputError(f'a clock shift needs finite times and a blend > 0, got '
                                    f'{t_s}, {delay_s}, {blend_s}')
        if self.shifts:
            last = self.shifts[-1]
            if t_s < last.start_s:
                raise InvalidInputError('clock shifts must come in time order')
            t_s = max(t_s, last.start_s + last.blend_s)
        before = self.delay(t_s)[0]
        if abs(delay_s - before) * 1.875 / blend_s >= 0.5:  # smoothstep5' peaks at 1.875
            raise InvalidInputError(f'a shift of {delay_s - before:.3f} s over {blend_s} s '
                                    'would change the pattern clock rate by half or more')
        self.shifts.append(ClockShift(t_s, blend_s, before, delay_s))
        self.end_time = float(self.table.t_s[-1]) + delay_s
        return t_s

    # --- sampling ----------------------------------------------------------------------------

    def sample_all(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired (q, q̇, q̈) of every joint at task time ``t_s``."""
        d, dd, ddd = self.delay(t_s)
        q, v, a = self._at(t_s - d)
        if np.any(self.com_offset != 0.0):
            q = self._corrected(t_s - d, q)
        rate = 1.0 - dd
        return q, v * rate, a * rate * rate - v * ddd

    def _corrected(self, tau: float, q_table: np.ndarray) -> np.ndarray:
        """The IK at pattern time ``tau`` with the CoM moved by :attr:`com_offset`, from
        the table's solution (q̇, q̈ stay the table's: the offset changes slowly)."""
        from lower_body_control.walking.leg_ik import LegIk, sole_pose
        from lower_body_description.robot_model import import_pinocchio

        pin = import_pinocchio()
        if self._ik is None:
            self._ik = LegIk(robot=self.robot)
        tab = self.table
        k = min(max(int(round(tau / self.params.dt_s)), 0), len(tab.t_s) - 1)
        guess_q = q_table if self._last is None else self._last
        shift = np.append(self.com_offset, 0.0)
        pelvis = tab.pelvis_m[k] + shift
        sample = self.pattern.sample(min(max(tau, 0.0), self.pattern.end_s))
        soles = {side: sole_pose(*sample.soles[side].pose) for side in LEGS}
        _, q, legs = self._ik.solve_com(sample.com + shift,
                                        pin.utils.rotate('z', sample.heading_rad), soles,
                                        guess_q, pelvis, tol_m=1e-6, max_iter=8)
        if not all(leg.reached for leg in legs.values()):
            return q_table
        self._last = q
        return q

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired (q, q̇, q̈) of the driven joints at task time ``t_s``."""
        q, v, a = self.sample_all(t_s)
        c = self._cols
        return q[c], v[c], a[c]

    def phase(self, t_s: float) -> np.ndarray:
        """The gait's phases (right, left) [rad, unwrapped] at task time ``t_s``: 2π per gait
        period of the pattern's clock, 0 at the first swing's lift-off, the legs π apart."""
        plan = self.pattern.plan
        first = plan.swings[0]
        right = 2 * math.pi * (self.pattern_time(t_s) - first.lift_off_s) \
            / self.params.gait_period_s + (0.0 if first.side == 'right' else math.pi)
        return np.array([right, right + math.pi])

    def pattern_sample(self, t_s: float):
        """The walking pattern (:class:`.walking.pattern.WalkingSample`) at task time
        ``t_s`` (its clock shifts applied; its rates are the pattern's own)."""
        return self.pattern.sample(self.pattern_time(t_s))

    def pelvis_motion(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The planned pelvis origin's position, velocity and acceleration (3,) at task time
        ``t_s`` (in the pattern's world; the walk's own plan, not a measurement)."""
        d, dd, ddd = self.delay(t_s)
        tab = self.table
        p, v, a = self._at(t_s - d, tab.pelvis_m, tab.pelvis_v, tab.pelvis_a)
        rate = 1.0 - dd
        return p, v * rate, a * rate * rate - v * ddd

    def _at(self, tau: float, q=None, v=None, a=None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, v, a) of the table's rows at pattern time ``tau`` (default the joints)."""
        tab = self.table
        if q is None:
            q, v, a = tab.q, tab.v, tab.a
        h = self.params.dt_s
        n = len(tab.t_s)
        x = tau / h
        k = int(round(x))
        if tau <= 0.0 or k >= n - 1 and x >= n - 1:
            k = 0 if tau <= 0.0 else n - 1
            return q[k].copy(), np.zeros(q.shape[1]), np.zeros(q.shape[1])
        if abs(x - k) < 1e-6:  # on the grid
            return q[k].copy(), v[k].copy(), a[k].copy()
        k = int(math.floor(x))
        return _hermite5(h, q[k], v[k], a[k], q[k + 1], v[k + 1], a[k + 1], x - k)
