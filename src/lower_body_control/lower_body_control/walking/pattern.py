"""The walking pattern: the footstep plan, its preview-control CoM and the swing feet,
sampled together at any time (what the leg IK turns into joint set-points).

The CoM moves at the constant height z_c of the preview model. Between two preview samples
it follows the cart-table model exactly (constant jerk over the period). Each sole stands
on its footstep or flies along its :class:`swing.SwingTrajectory`. The heading is the
circular mean of the two soles' yaws (the pelvis's yaw target).

``lateral=False`` holds the CoM's y at the start feet's midpoint (for a straight walk
along x): the planarizer holds the pelvis's lateral motion, so on it the walk needs no
lateral sway.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from lower_body_control.walking.footsteps import FootstepPlan
from lower_body_control.walking.swing import CLEARANCE_M, SoleMotion, SwingTrajectory
from lower_body_control.walking.zmp_preview import ComTrajectory, PreviewController
from lower_body_msgs_py.joints import LEGS


@dataclass(frozen=True)
class WalkingSample:
    """The pattern at ``t_s``: the support ('right', 'left' or 'double'), the CoM's
    position, velocity, acceleration (3,) [m, m/s, m/s²], the reference ZMP and the
    model's (x, y) [m], each sole's :class:`swing.SoleMotion`, the heading [rad]."""

    t_s: float
    support: str
    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp_reference: np.ndarray
    zmp: np.ndarray
    soles: dict[str, SoleMotion]
    heading_rad: float


class WalkingPattern:
    """A :class:`footsteps.FootstepPlan` with its CoM by ``preview`` (from rest over the
    start feet's midpoint), computed ``settle_s`` past the plan's end."""

    def __init__(self, plan: FootstepPlan, preview: PreviewController,
                 clearance_m: float = CLEARANCE_M, settle_s: float = 1.0,
                 lateral: bool = True):
        self.plan, self.preview = plan, preview
        dt = preview.params.dt_s
        self.t_s = np.arange(int(math.ceil((plan.duration_s + settle_s) / dt)) + 1) * dt
        self.com: ComTrajectory = preview.run(plan.zmp_reference(self.t_s))
        if not lateral:
            c = self.com
            mid = plan.zmp_reference(0.0)[1]
            self.com = ComTrajectory(
                c.t_s, *(np.column_stack([a[:, 0], np.full(len(a), v)]) for a, v in (
                    (c.position, mid), (c.velocity, 0.0), (c.acceleration, 0.0), (c.zmp, mid),
                    (c.reference, mid))))
        self.com_height_m = preview.params.com_height_m
        self._swings = {side: [SwingTrajectory(s, clearance_m) for s in plan.swings
                               if s.side == side] for side in LEGS}

    @property
    def end_s(self) -> float:
        return float(self.t_s[-1])

    def sample(self, t_s: float) -> WalkingSample:
        """The pattern at ``t_s`` (held at its last sample after :attr:`end_s`)."""
        dt = self.preview.params.dt_s
        t = min(max(t_s, 0.0), self.end_s)
        k = min(int(t / dt), len(self.t_s) - 2)
        tau = t - self.t_s[k]
        c = self.com
        jerk = (c.acceleration[k + 1] - c.acceleration[k]) / dt
        pos = c.position[k] + c.velocity[k] * tau + c.acceleration[k] * tau ** 2 / 2 \
            + jerk * tau ** 3 / 6
        vel = c.velocity[k] + c.acceleration[k] * tau + jerk * tau ** 2 / 2
        acc = c.acceleration[k] + jerk * tau
        soles = {side: self._sole(side, t) for side in LEGS}
        yaws = [soles[side].pose[3] for side in LEGS]
        heading = math.atan2(sum(map(math.sin, yaws)), sum(map(math.cos, yaws)))
        zmp = pos - self.com_height_m / self.preview.params.gravity_m_s2 * acc
        return WalkingSample(t, self.plan.support(t), np.append(pos, self.com_height_m),
                             np.append(vel, 0.0), np.append(acc, 0.0),
                             self.plan.zmp_reference(t), zmp, soles, heading)

    def _sole(self, side: str, t_s: float) -> SoleMotion:
        for swing in self._swings[side]:
            if swing.swing.lift_off_s <= t_s <= swing.swing.touchdown_s:
                return swing.sample(t_s)
        step = self.plan.footstep(side, t_s)
        return SoleMotion(np.array([step.x_m, step.y_m, 0.0, step.yaw_rad]), np.zeros(4),
                          np.zeros(4))
