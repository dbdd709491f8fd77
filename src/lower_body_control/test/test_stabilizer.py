"""The stabiliser's pieces against hand-computed cases: each sole's centre of pressure
(−τ_y/f_z, τ_x/f_z), both feet's ZMP by vertical force (and that it is the summed wrench's
ZMP), the CoM-ZMP feedback's value and its stability condition, and touchdown with
hysteresis."""
from __future__ import annotations

import math

import numpy as np
import pytest
from lower_body_control.walking.stabilizer import (
    TouchdownDetector,
    ZmpFeedback,
    measured_zmp,
    sole_cop,
)
from lower_body_msgs_py.errors import InvalidInputError

pin = pytest.importorskip('pinocchio')

RIGHT = pin.SE3(np.eye(3), np.array([0.1, -0.09, 0.0]))
LEFT = pin.SE3(pin.utils.rotate('z', math.pi / 2), np.array([0.0, 0.09, 0.0]))
#: force, torque in each sole frame about its centre; friction in x does not move the CoP
WRENCHES = {'right': (np.array([10.0, 0.0, 200.0]), np.array([2.0, -4.0, 0.5])),
            'left': (np.array([0.0, -5.0, 100.0]), np.array([1.0, 3.0, 0.0]))}


def test_a_soles_cop_is_the_closed_form():
    np.testing.assert_allclose(sole_cop(*WRENCHES['right']), [0.02, 0.01])   # 4/200, 2/200
    np.testing.assert_allclose(sole_cop(*WRENCHES['left']), [-0.03, 0.01])
    assert sole_cop(np.array([0.0, 0.0, 1.0]), np.zeros(3)) is None          # unloaded


def test_both_feet_zmp_is_weighted_by_vertical_force():
    # right CoP in the world (0.12, −0.08); left (−0.03, 0.01) turned 90°: (−0.01, 0.06)
    expected = [(200 * 0.12 + 100 * -0.01) / 300, (200 * -0.08 + 100 * 0.06) / 300, 0.0]
    np.testing.assert_allclose(measured_zmp({'right': RIGHT, 'left': LEFT}, WRENCHES),
                               expected, atol=1e-15)
    # the same as the ZMP of the summed wrench about the world origin (level soles)
    force, moment = np.zeros(3), np.zeros(3)
    for pose, (f, tau) in ((RIGHT, WRENCHES['right']), (LEFT, WRENCHES['left'])):
        f_w = pose.rotation @ f
        force += f_w
        moment += pose.rotation @ tau + np.cross(pose.translation, f_w)
    np.testing.assert_allclose([-moment[1] / force[2], moment[0] / force[2]], expected[:2],
                               atol=1e-15)
    # one foot unloaded: the other's CoP
    lifted = {**WRENCHES, 'left': (np.zeros(3), np.zeros(3))}
    np.testing.assert_allclose(measured_zmp({'right': RIGHT, 'left': LEFT}, lifted),
                               [0.12, -0.08, 0.0], atol=1e-15)
    assert measured_zmp({'right': RIGHT}, {'right': (np.zeros(3), np.zeros(3))}) is None


def test_the_com_zmp_feedback_is_its_formula():
    fb = ZmpFeedback(k_zmp=2.0, k_com=5.0)
    out = fb.velocity_correction([0.03, -0.01], [0.02, 0.0], [0.10, 0.05], [0.11, 0.04])
    np.testing.assert_allclose(out, [2 * 0.01 - 5 * -0.01, 2 * -0.01 - 5 * 0.01])


@pytest.mark.parametrize('gains', [(2.0, 5.0), (4.0, 4.5)])
def test_the_feedback_gives_the_pendulum_its_closed_form_error(gains):
    # the linear inverted pendulum (p = x − ẍ/ω²) whose CoM velocity is the correction
    # (the plan: standing still at 0), integrated implicitly: each step's acceleration is
    # the one whose ZMP makes the new velocity the correction (the law is affine in p)
    k_zmp, k_com = gains
    omega2, dt, e0 = 9.81 / 0.416, 1e-4, 0.01
    fb = ZmpFeedback(k_zmp, k_com)

    def miss(a, x, v):
        return v + a * dt - fb.velocity_correction(x - a / omega2, 0.0, x, 0.0)

    x, v, errors = e0, 0.0, []
    for _ in range(int(1.0 / dt)):
        a = -miss(0.0, x, v) / (miss(1.0, x, v) - miss(0.0, x, v))
        v += a * dt
        x += v * dt
        errors.append(x)
    # (k_zmp/ω²) ë + ė + (k_com − k_zmp) e = 0 from rest at e0
    s1, s2 = np.roots([k_zmp / omega2, 1.0, k_com - k_zmp]).astype(complex)
    t = dt * np.arange(1, len(errors) + 1)
    exact = np.real(e0 * (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1))
    np.testing.assert_allclose(errors, exact, atol=2e-3 * e0)
    assert abs(errors[-1]) < 0.7 * e0 and np.real([s1, s2]).max() < 0


def test_an_unstable_feedback_is_refused():
    with pytest.raises(InvalidInputError):
        ZmpFeedback(k_zmp=5.0, k_com=2.0)
    with pytest.raises(InvalidInputError):
        ZmpFeedback(k_zmp=0.0, k_com=2.0)


def test_touchdown_and_liftoff_have_hysteresis():
    det = TouchdownDetector(on_n=50.0, off_n=15.0)
    forces = [0, 20, 49, 51, 40, 49, 55, 16, 20, 14, 30, 49, 60, 10]
    events = [(t, e) for t, f in enumerate(forces) if (e := det.update(float(t), f))]
    assert events == [(3, 'touchdown'), (9, 'liftoff'), (12, 'touchdown'), (13, 'liftoff')]
    assert det.touchdowns_s == [3.0, 12.0] and not det.in_contact
    with pytest.raises(InvalidInputError):
        TouchdownDetector(on_n=10.0, off_n=20.0)


def test_the_stance_leg_gives_the_com_where_the_kinematics_put_it():
    """A pelvis pitched and moved, the sole where forward kinematics put it: the estimate
    from that sole, the encoders and the pitch is the model's CoM, to 1e-12 m."""
    pin = pytest.importorskip('pinocchio')
    from lower_body_control.walking.leg_ik import LegIk
    from lower_body_control.walking.stabilizer import stance_com
    from lower_body_control.walking.standing import standing_posture

    ik = LegIk()
    q = standing_posture() + 0.05
    pelvis = pin.SE3(pin.utils.rotate('y', 0.03), np.array([0.4, 0.0, 0.7]))
    sole = pelvis.act(ik.sole_in_pelvis('left', q))
    flat = pin.SE3(np.eye(3), sole.translation)  # the sole frame's origin is what counts
    com = stance_com(ik, q, pelvis.rotation, 'left', flat)
    np.testing.assert_allclose(com, pelvis.act(ik.com_in_pelvis(q)), atol=1e-12)


def test_the_com_offset_integrates_the_feedback_and_is_bounded():
    from lower_body_control.walking.stabilizer import ComOffset, ZmpFeedback

    off = ComOffset(ZmpFeedback(1.0, 3.0), dt_s=0.005, limit_m=0.01)
    # the ZMP 2 cm ahead of its reference, the CoM 1 cm ahead: Δẋ = 0.02 − 0.03 per s
    out = off.update([0.02, 0.0], np.zeros(2), [0.01, 0.05], np.zeros(2), axes=(0,))
    np.testing.assert_allclose(out, [-0.01 * 0.005, 0.0], atol=1e-15)  # y not an axis
    for _ in range(10000):
        off.update([0.0, 0.0], np.zeros(2), [0.1, 0.0], np.zeros(2))
    np.testing.assert_allclose(off.offset, [-0.01, 0.0])
