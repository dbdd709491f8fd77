"""The walking pattern samples its blocks consistently: the preview CoM at its samples and
the cart-table model in between (the ZMP p = x − (z_c/g) ẍ throughout), the soles on their
footsteps on the ground and continuous at lift-off and touchdown."""
from __future__ import annotations

import numpy as np
import pytest
from lower_body_control.walking.footsteps import FootstepParams, plan_footsteps
from lower_body_control.walking.pattern import WalkingPattern
from lower_body_control.walking.standing import GRAVITY_M_S2, standing_geometry
from lower_body_control.walking.zmp_preview import PreviewController, PreviewParams
from lower_body_msgs_py.joints import LEGS

Z_C = standing_geometry().com_height_m


@pytest.fixture(scope='module')
def pattern():
    plan = plan_footsteps(FootstepParams(n_steps=3, turn_rad=0.2))
    return WalkingPattern(plan, PreviewController(PreviewParams(Z_C)), settle_s=0.5)


def test_the_com_is_the_previews_and_the_cart_tables_in_between(pattern):
    for k in (0, 1, 137, 600):
        s = pattern.sample(pattern.t_s[k])
        np.testing.assert_allclose(s.com[:2], pattern.com.position[k], atol=1e-15)
        assert s.com[2] == Z_C
    dt = pattern.preview.params.dt_s
    for t in np.linspace(0.3, pattern.plan.duration_s, 17) + 0.37 * dt:
        s = pattern.sample(t)
        np.testing.assert_allclose(s.zmp, s.com[:2] - Z_C / GRAVITY_M_S2 * s.com_acceleration[:2],
                                   atol=1e-15)
        h = 1e-6
        before, after = pattern.sample(t - h), pattern.sample(t + h)
        np.testing.assert_allclose(s.com_velocity, (after.com - before.com) / (2 * h),
                                   atol=1e-7)
        np.testing.assert_allclose(s.com_acceleration,
                                   (after.com_velocity - before.com_velocity) / (2 * h),
                                   atol=1e-5)


def test_the_soles_stand_on_their_footsteps_and_fly_continuously(pattern):
    plan = pattern.plan
    for swing in plan.swings:
        for t, step in ((swing.lift_off_s, swing.lift), (swing.touchdown_s, swing.land)):
            for d in (-1e-9, 1e-9):
                pose = pattern.sample(t + d).soles[swing.side].pose
                np.testing.assert_allclose(pose, [step.x_m, step.y_m, 0.0, step.yaw_rad],
                                           atol=1e-8)
        mid = 0.5 * (swing.lift_off_s + swing.touchdown_s)
        s = pattern.sample(mid)
        assert s.support == ('left' if swing.side == 'right' else 'right')
        other = 'left' if swing.side == 'right' else 'right'
        assert s.soles[other].pose[2] == 0.0 and s.soles[swing.side].pose[2] > 0.0
    end = pattern.sample(pattern.end_s + 1.0)
    assert end.support == 'double'
    assert all(end.soles[side].pose[2] == 0.0 for side in LEGS)
    assert end.heading_rad == pytest.approx(0.2, abs=1e-12)


def test_without_lateral_sway_the_com_stays_on_the_midline():
    plan = plan_footsteps(FootstepParams(n_steps=3))
    flat = WalkingPattern(plan, PreviewController(PreviewParams(Z_C)), settle_s=0.5,
                          lateral=False)
    for t in np.linspace(0.0, flat.end_s, 23):
        s = flat.sample(t)
        assert s.com[1] == 0.0 and s.com_velocity[1] == 0.0 and s.com_acceleration[1] == 0.0
        assert s.zmp[1] == 0.0
