"""A footstep plan from gait parameters, and its ZMP reference.

A footstep is where a sole's centre (the foot wrench's point, ``base.sole``) is put on the
ground, its yaw, and when it is there. The walk alternates the feet in anti-phase: one step
every half gait period (the CPG's period 0.8 s gives 0.4 s per step). Each step is single
support (the swing foot in the air) for (1 − d) of the step period, then double support
for d of it, d the double-support fraction.

Timeline: both feet at their start, the ZMP held at their midpoint for ``start_hold_s``,
then moved to the first stance foot over ``start_shift_s``; ``n_steps`` steps of
``step_length_m`` (each lands the swing foot that far ahead of the stance foot,
``step_width_m`` beside it); a closing step that lands the swing foot beside the stance
foot; a final double support of ``final_double_support_s``.

Turning: the heading turns by ``turn_rad`` spread evenly over ``turn_steps`` steps (0: all
``n_steps``) from step ``turn_first_step`` on, about the stance foot: step k lands at
p_stance + Rz(θ_k) (L, ±w), with yaw θ_k = turn · clip((k − first + 1)/turn_steps, 0, 1).

ZMP reference (the usual piecewise plan, e.g. Kajita et al. 2003, Fig. 6): at the stance
foot's sole centre in single support, moving linearly from the foot that is about to lift
to the one just landed in double support; at the start held at the midpoint of the feet,
then moved linearly to the first stance foot; in the final double support moved to the
midpoint of the last two feet, where it stays. The start hold lets a preview controller
begin the CoM's motion before the ZMP's: without it, the CoM at rest cannot follow a
reference that moves from t = 0 without a ZMP excursion far outside the feet.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from lower_body_msgs_py.errors import InvalidInputError

SIDES = ('right', 'left')


def _other(side: str) -> str:
    return 'left' if side == 'right' else 'right'


@dataclass(frozen=True)
class Footstep:
    """A sole on the ground: its centre (x, y) [m] and yaw [rad] in the world, from
    ``start_s`` (touchdown; 0 for the start posture) to ``end_s`` (lift-off; inf for the
    last)."""

    side: str
    x_m: float
    y_m: float
    yaw_rad: float
    start_s: float
    end_s: float = math.inf

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


@dataclass(frozen=True)
class Swing:
    """One foot's flight: from footstep ``lift`` at ``lift_off_s`` to ``land`` at
    ``touchdown_s``."""

    side: str
    lift: Footstep
    land: Footstep

    @property
    def lift_off_s(self) -> float:
        return self.lift.end_s

    @property
    def touchdown_s(self) -> float:
        return self.land.start_s


@dataclass(frozen=True)
class FootstepParams:
    """Parameters of a walk (SI units). ``step_period_s`` is half the gait period (the feet
    in anti-phase); ``step_width_m`` the lateral distance between the soles' centres (the
    hip spacing, :attr:`standing.StandingGeometry.hip_spacing_m`, 0.18 m)."""

    step_length_m: float = 0.10
    step_width_m: float = 0.18
    step_period_s: float = 0.4
    double_support_fraction: float = 0.2
    n_steps: int = 6
    turn_rad: float = 0.0
    first_swing: str = 'right'
    turn_first_step: int = 1
    turn_steps: int = 0
    start_hold_s: float = 1.0
    start_shift_s: float = 0.4
    final_double_support_s: float = 0.4

    def __post_init__(self) -> None:
        finite = all(math.isfinite(v) for v in (
            self.step_length_m, self.step_width_m, self.step_period_s, self.turn_rad,
            self.start_hold_s, self.start_shift_s, self.final_double_support_s))
        if not (finite and self.step_width_m > 0 and self.step_period_s > 0
                and 0 < self.double_support_fraction < 1 and self.n_steps >= 1
                and self.first_swing in SIDES and self.start_hold_s >= 0 and self.start_shift_s > 0
                and self.final_double_support_s > 0 and self.turn_first_step >= 1
                and self.turn_steps >= 0):
            raise InvalidInputError(f'bad footstep parameters {self}')

    @property
    def single_support_s(self) -> float:
        return (1.0 - self.double_support_fraction) * self.step_period_s

    @property
    def double_support_s(self) -> float:
        return self.double_support_fraction * self.step_period_s


@dataclass(frozen=True)
class FootstepPlan:
    """Timed footsteps (``steps``: the two start footsteps, right first, then one per
    landing, in time order) and the flights between them (``swings``)."""

    params: FootstepParams
    steps: tuple[Footstep, ...]
    swings: tuple[Swing, ...]
    duration_s: float
    _knots: tuple[np.ndarray, np.ndarray] = field(repr=False, compare=False)

    def zmp_reference(self, t_s: float | np.ndarray) -> np.ndarray:
        """The reference ZMP (x, y) [m] at ``t_s`` (shape (..., 2); held after the end)."""
        times, points = self._knots
        t = np.asarray(t_s, float)
        return np.stack([np.interp(t, times, points[:, 0]), np.interp(t, times, points[:, 1])],
                        axis=-1)

    def support(self, t_s: float) -> str:
        """'right' or 'left' (the stance foot) in single support, else 'double'."""
        for swing in self.swings:
            if swing.lift_off_s <= t_s < swing.touchdown_s:
                return _other(swing.side)
        return 'double'

    def footstep(self, side: str, t_s: float) -> Footstep:
        """The ``side`` foot's footstep on the ground at ``t_s``, or the last one it left
        (in flight); its start footstep before t = 0."""
        found = [s for s in self.steps if s.side == side and s.start_s <= max(t_s, 0.0)]
        return found[-1]


def _turned(p: FootstepParams, k: int) -> float:
    """The fraction of the turn done by step k (1 from the last turning step on)."""
    if not p.turn_steps:
        return min(k, p.n_steps) / p.n_steps
    return min(max(k - p.turn_first_step + 1, 0), p.turn_steps) / p.turn_steps


def plan_footsteps(params: FootstepParams | None = None, start_x_m: float = 0.0,
                   start_y_m: float = 0.0, start_yaw_rad: float = 0.0) -> FootstepPlan:
    """The :class:`FootstepPlan` of ``params`` from standing with the soles' midpoint at
    (``start_x_m``, ``start_y_m``), heading ``start_yaw_rad``."""
    p = params or FootstepParams()
    lateral = {'right': -1.0, 'left': 1.0}

    def offset(x: float, y: float, yaw: float, dx: float, dy: float) -> tuple[float, float]:
        c, s = math.cos(yaw), math.sin(yaw)
        return x + c * dx - s * dy, y + s * dx + c * dy

    # placements: [side, x, y, yaw, touchdown, lift-off]; the two start ones first
    places = [[side, *offset(start_x_m, start_y_m, start_yaw_rad, 0.0,
                             0.5 * lateral[side] * p.step_width_m), start_yaw_rad, 0.0, math.inf]
              for side in SIDES]
    on_ground = {'right': 0, 'left': 1}
    flights = []  # (side, index lifted, index landed)
    midpoint = np.mean([places[0][1:3], places[1][1:3]], axis=0)
    swing_side = p.first_swing
    t0 = p.start_hold_s + p.start_shift_s  # step k lifts off at t0 + (k - 1) step periods
    t = t0
    first_stance = np.array(places[on_ground[_other(swing_side)]][1:3])
    knots = [(0.0, midpoint), (p.start_hold_s, midpoint), (t, first_stance)]
    for k in range(1, p.n_steps + 2):
        closing = k == p.n_steps + 1
        stance = places[on_ground[_other(swing_side)]]
        yaw = start_yaw_rad + p.turn_rad * _turned(p, k)
        # the swing foot lands beside the stance foot, in the new heading's frame
        x, y = offset(stance[1], stance[2], yaw, 0.0 if closing else p.step_length_m,
                      lateral[swing_side] * p.step_width_m)
        touchdown = t + p.single_support_s
        places[on_ground[swing_side]][5] = t
        places.append([swing_side, x, y, yaw, touchdown, math.inf])
        flights.append((swing_side, on_ground[swing_side], len(places) - 1))
        on_ground[swing_side] = len(places) - 1
        knots.append((touchdown, np.array(stance[1:3])))
        if closing:
            end = touchdown + p.final_double_support_s
            knots.append((end, np.mean([places[i][1:3] for i in on_ground.values()], axis=0)))
        else:
            t = t0 + k * p.step_period_s
            knots.append((t, np.array([x, y])))
        swing_side = _other(swing_side)
    steps = tuple(Footstep(*place) for place in places)
    swings = tuple(Swing(side, steps[i], steps[j]) for side, i, j in flights)
    times = np.array([k[0] for k in knots])
    points = np.array([k[1] for k in knots])
    return FootstepPlan(p, steps, swings, end, (times, points))
