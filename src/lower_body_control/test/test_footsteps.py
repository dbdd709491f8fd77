"""The footstep plan and its ZMP reference against their closed forms: the step timing from
the gait period, the footsteps' geometry (straight and turning), the ZMP pieces."""
from __future__ import annotations

import math

import numpy as np
import pytest
from lower_body_control.gait import GaitParams
from lower_body_control.walking.footsteps import FootstepParams, plan_footsteps
from lower_body_control.walking.standing import standing_geometry
from lower_body_msgs_py.errors import InvalidInputError


def test_the_standing_geometry_is_the_urdfs():
    g = standing_geometry()
    assert g.hip_spacing_m == pytest.approx(0.18, abs=1e-12)  # hip mounts at y = ±0.09
    # pelvis to hip 0.05 + 0.05, thigh 0.294, shank 0.2952 at hip −0.3, knee 0.6, ankle −0.3
    # (thigh and shank each 0.3 rad from vertical), ankle to sole 0.0468
    height = 0.1 + (0.294 + 0.2952) * math.cos(0.3) + 0.0468
    assert g.pelvis_height_m == pytest.approx(height, abs=1e-12)
    assert 0.3 < g.com_height_m < g.pelvis_height_m


def test_steps_alternate_every_half_gait_period():
    p = FootstepParams(step_period_s=GaitParams().period_s / 2, n_steps=5)
    plan = plan_footsteps(p)
    assert len(plan.swings) == p.n_steps + 1  # the closing step
    t0 = p.start_hold_s + p.start_shift_s
    for k, swing in enumerate(plan.swings):
        assert swing.side == ('right', 'left')[k % 2]
        assert swing.lift_off_s == pytest.approx(t0 + k * 0.4, abs=1e-12)
        assert swing.touchdown_s - swing.lift_off_s == pytest.approx(0.8 * 0.4, abs=1e-12)
    assert plan.support(t0 - 1e-9) == 'double'
    assert plan.support(t0 + 0.1) == 'left'       # the right foot swings first
    assert plan.support(t0 + 0.33) == 'double'     # 0.32 s single, 0.08 s double support
    assert plan.support(t0 + 0.5) == 'right'
    assert plan.duration_s == pytest.approx(t0 + 5 * 0.4 + 0.32 + p.final_double_support_s)


def test_straight_footsteps_are_step_length_apart_and_width_wide():
    p = FootstepParams(step_length_m=0.12, step_width_m=0.18, n_steps=4)
    plan = plan_footsteps(p)
    xy = np.array([[s.x_m, s.y_m] for s in plan.steps])
    sides = [s.side for s in plan.steps]
    assert sides == ['right', 'left', 'right', 'left', 'right', 'left', 'right']
    np.testing.assert_allclose(xy[:, 0], [0, 0, 0.12, 0.24, 0.36, 0.48, 0.48], atol=1e-12)
    np.testing.assert_allclose(xy[:, 1], [-0.09 if s == 'right' else 0.09 for s in sides],
                               atol=1e-12)
    assert all(s.yaw_rad == 0.0 for s in plan.steps)
    # each footstep stays until the swing that leaves it lifts off
    for swing in plan.swings:
        assert swing.lift.end_s == swing.lift_off_s and swing.land.start_s == swing.touchdown_s
    assert math.isinf(plan.steps[-1].end_s) and math.isinf(plan.steps[-2].end_s)


def test_a_turn_is_spread_over_the_steps_about_the_stance_foot():
    turn, n = math.radians(30.0), 6
    p = FootstepParams(step_length_m=0.1, step_width_m=0.18, n_steps=n, turn_rad=turn,
                       first_swing='left')
    plan = plan_footsteps(p)
    for k, swing in enumerate(plan.swings, start=1):
        stance = plan.footstep('right' if swing.side == 'left' else 'left', swing.lift_off_s)
        yaw = turn * min(k, n) / n
        assert swing.land.yaw_rad == pytest.approx(yaw, abs=1e-12)
        # the landing, seen from the stance foot in the new heading: (L, ±w)
        c, s = math.cos(yaw), math.sin(yaw)
        d = swing.land.position - stance.position
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        length = 0.0 if k == n + 1 else 0.1
        np.testing.assert_allclose(local, [length, 0.18 if swing.side == 'left' else -0.18],
                                   atol=1e-12)
    assert plan.steps[-1].yaw_rad == pytest.approx(turn, abs=1e-12)


def test_the_zmp_reference_is_in_the_stance_foot_and_linear_in_double_support():
    plan = plan_footsteps(FootstepParams(n_steps=4))
    p = plan.params
    t0 = p.start_hold_s + p.start_shift_s
    np.testing.assert_allclose(plan.zmp_reference(0.5 * p.start_hold_s), [0.0, 0.0])
    np.testing.assert_allclose(plan.zmp_reference(p.start_hold_s + 0.5 * p.start_shift_s),
                               [0.0, 0.045], atol=1e-12)
    for swing in plan.swings:
        stance = plan.footstep('right' if swing.side == 'left' else 'left', swing.lift_off_s)
        for tau in np.linspace(0.0, 1.0, 7):
            t = swing.lift_off_s + tau * (swing.touchdown_s - swing.lift_off_s)
            np.testing.assert_allclose(plan.zmp_reference(t), stance.position, atol=1e-12)
    for a, b in zip(plan.swings[:-1], plan.swings[1:]):   # double support: a's stance -> b's
        stance = plan.footstep(b.side, a.touchdown_s - 1e-9)
        for tau in (0.0, 0.25, 0.5, 1.0):
            t = a.touchdown_s + tau * (b.lift_off_s - a.touchdown_s)
            expected = (1 - tau) * stance.position + tau * a.land.position
            np.testing.assert_allclose(plan.zmp_reference(t), expected, atol=1e-12)
    last = 0.5 * (plan.steps[-1].position + plan.steps[-2].position)
    np.testing.assert_allclose(plan.zmp_reference(plan.duration_s + 5.0), last, atol=1e-12)
    assert plan.swings[0].lift_off_s == pytest.approx(t0)


@pytest.mark.parametrize('bad', [dict(double_support_fraction=0.0), dict(n_steps=0),
                                 dict(step_period_s=-0.4), dict(first_swing='middle'),
                                 dict(step_length_m=math.nan), dict(start_shift_s=0.0)])
def test_bad_parameters_are_refused(bad):
    with pytest.raises(InvalidInputError):
        FootstepParams(**bad)
