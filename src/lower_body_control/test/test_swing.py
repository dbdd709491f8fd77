"""The swing-foot trajectory against its closed form: the footsteps and zero velocity and
acceleration at lift-off and touchdown, the clearance at mid-flight and nowhere more, and
derivatives that are the positions' own."""
from __future__ import annotations

import math

import numpy as np
import pytest
from lower_body_control.walking.footsteps import Footstep, Swing
from lower_body_control.walking.swing import SwingTrajectory, lift_profile
from lower_body_msgs_py.errors import InvalidInputError

LIFT = Footstep('right', 0.0, -0.09, 0.1, 0.0, 1.0)
LAND = Footstep('right', 0.2, -0.07, -0.2, 1.32)
SWING = SwingTrajectory(Swing('right', LIFT, LAND), clearance_m=0.05)


def test_it_leaves_and_reaches_the_footsteps_at_rest():
    for t, step in ((1.0, LIFT), (1.32, LAND)):
        m = SWING.sample(t)
        np.testing.assert_allclose(m.pose, [step.x_m, step.y_m, 0.0, step.yaw_rad], atol=1e-15)
        np.testing.assert_allclose(m.velocity, 0.0, atol=1e-12)
        np.testing.assert_allclose(m.acceleration, 0.0, atol=1e-9)
    # on the ground before and after
    np.testing.assert_allclose(SWING.sample(0.5).pose, [0.0, -0.09, 0.0, 0.1])
    np.testing.assert_allclose(SWING.sample(2.0).pose, [0.2, -0.07, 0.0, -0.2])


def test_the_clearance_is_reached_at_mid_flight_and_never_exceeded():
    t = np.linspace(1.0, 1.32, 3201)
    z = np.array([SWING.sample(v).pose[2] for v in t])
    assert z.max() == pytest.approx(0.05, abs=1e-15)
    assert t[np.argmax(z)] == pytest.approx(1.16, abs=1e-12)
    assert np.all(z >= 0.0)
    mid = SWING.sample(1.16)
    np.testing.assert_allclose(mid.pose[[0, 1, 3]], [0.1, -0.08, -0.05], atol=1e-12)
    assert mid.velocity[2] == pytest.approx(0.0, abs=1e-12)


def test_the_derivatives_are_the_trajectorys_own():
    h = 1e-6
    for t in np.linspace(1.01, 1.31, 9):
        p0, p1, p2 = (SWING.sample(t + d).pose for d in (-h, 0.0, h))
        m = SWING.sample(t)
        np.testing.assert_allclose(m.velocity, (p2 - p0) / (2 * h), rtol=1e-6, atol=1e-8)
        v0, v2 = SWING.sample(t - h).velocity, SWING.sample(t + h).velocity
        np.testing.assert_allclose(m.acceleration, (v2 - v0) / (2 * h), rtol=1e-5, atol=1e-5)
        assert np.allclose(p1, m.pose)


def test_the_lift_profile_is_64_tau3_one_minus_tau3():
    for tau in np.linspace(0.0, 1.0, 11):
        assert lift_profile(tau)[0] == pytest.approx(64 * tau ** 3 * (1 - tau) ** 3, abs=1e-15)
    assert lift_profile(0.5) == (1.0, 0.0, pytest.approx(-24.0))


def test_the_yaw_takes_the_short_way_round():
    lift = Footstep('left', 0.0, 0.0, math.pi - 0.1, 0.0, 0.0)
    land = Footstep('left', 0.0, 0.0, -math.pi + 0.1, 1.0)
    mid = SwingTrajectory(Swing('left', lift, land)).sample(0.5)
    assert math.remainder(mid.pose[3] - math.pi, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_a_flight_without_time_is_refused():
    with pytest.raises(InvalidInputError):
        SwingTrajectory(Swing('right', LIFT, Footstep('right', 0.1, 0.0, 0.0, 1.0)))
