"""ZMP preview control (Kajita et al. 2003) against its closed forms: the Riccati equation,
the cart-table ZMP p = x − (z_c/g) ẍ of the output, the preview gains' decay, a constant
reference's steady state, and the ZMP's tracking of a walk's reference."""
from __future__ import annotations

import numpy as np
import pytest
from lower_body_control.walking.footsteps import FootstepParams, plan_footsteps
from lower_body_control.walking.standing import GRAVITY_M_S2, standing_geometry
from lower_body_control.walking.zmp_preview import (
    PreviewController,
    PreviewParams,
    cart_table,
    solve_dare,
)
from lower_body_msgs_py.errors import InvalidInputError

Z_C = standing_geometry().com_height_m
#: ZMP tracking bound after the start, single and double support [m] (docs/walking.md).
TRACKING_BOUND_M = 0.01


@pytest.fixture(scope='module')
def controller():
    return PreviewController(PreviewParams(Z_C, dt_s=0.005, preview_s=1.6))


@pytest.fixture(scope='module')
def walk(controller):
    plan = plan_footsteps(FootstepParams(n_steps=8, turn_rad=0.3))
    t = np.arange(int(round((plan.duration_s + 2.0) / 0.005)) + 1) * 0.005
    return plan, controller.run(plan.zmp_reference(t))


def test_the_riccati_solution_satisfies_its_equation(controller):
    a, b, q, r = controller._augmented
    p = controller.riccati
    rhs = a.T @ p @ a - a.T @ p @ b @ np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a) + q
    assert np.abs(rhs - p).max() <= 1e-12 * np.abs(p).max()
    assert np.all(np.linalg.eigvalsh(p) > -1e-9 * np.abs(p).max())
    # the closed loop is stable
    k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    assert np.abs(np.linalg.eigvals(a - b @ k)).max() < 1.0


def test_the_doubling_solves_a_scalar_riccati_equation_in_closed_form():
    # p = a² p − a² p² b² / (r + b² p) + q  <=>  b² p² + (r − a² r − q b²) p − q r = 0
    a, b, q, r = 1.2, 0.5, 2.0, 0.3
    c1 = r - a * a * r - q * b * b
    exact = (-c1 + np.sqrt(c1 * c1 + 4 * b * b * q * r)) / (2 * b * b)
    p = solve_dare(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert p[0, 0] == pytest.approx(exact, rel=1e-13)


def test_the_output_zmp_is_the_cart_table_formula(walk, controller):
    _, tr = walk
    np.testing.assert_allclose(tr.zmp, tr.position - Z_C / GRAVITY_M_S2 * tr.acceleration,
                               rtol=0, atol=1e-15)
    # and the states follow the cart-table model with a constant jerk per period
    dt = controller.params.dt_s
    jerk = np.diff(tr.acceleration, axis=0) / dt
    pos = tr.position[:-1] + tr.velocity[:-1] * dt + tr.acceleration[:-1] * dt ** 2 / 2 \
        + jerk * dt ** 3 / 6
    vel = tr.velocity[:-1] + tr.acceleration[:-1] * dt + jerk * dt ** 2 / 2
    np.testing.assert_allclose(pos, tr.position[1:], atol=1e-12)
    np.testing.assert_allclose(vel, tr.velocity[1:], atol=1e-12)


def test_the_preview_gains_decay_over_the_horizon(controller):
    g = np.abs(controller.gain_preview)
    assert controller.gain_preview[0] == -controller.gain_integral
    peak = int(np.argmax(g))
    assert np.all(np.diff(g[peak:]) < 0)            # monotone after their peak
    assert g[-1] < 5e-3 * g[peak]  # 2.0e-3 at z_c = 0.621 m: the slower pendulum's tail
    # the previewed future adds up to what holds a constant reference: Σ G_p = −G_x[0]
    # (0.18 % short at z_c = 0.621 m: the horizon's truncated tail)
    assert controller.gain_preview.sum() == pytest.approx(-controller.gain_state[0], rel=3e-3)


def test_a_constant_reference_gives_a_com_that_converges_to_it(controller):
    tr = controller.run(np.full((800, 2), [0.05, -0.03]), initial_state=np.zeros((3, 2)))
    np.testing.assert_allclose(tr.position[-1], [0.05, -0.03], atol=1e-6)
    np.testing.assert_allclose(tr.velocity[-1], 0.0, atol=1e-6)
    np.testing.assert_allclose(tr.zmp[-1], [0.05, -0.03], atol=1e-6)


def test_the_zmp_tracks_a_walks_reference(walk, controller):
    plan, tr = walk
    err = np.linalg.norm(tr.zmp - tr.reference, axis=1)
    single = np.array([plan.support(t) != 'double' for t in tr.t_s])
    assert err[single].max() < TRACKING_BOUND_M
    # the start: the reference's first move is inside the horizon from t = 0, and the CoM
    # at rest answers at once (19 mm, both feet down)
    assert err.max() < 2 * TRACKING_BOUND_M
    # and it ends at rest over the last feet's midpoint
    np.testing.assert_allclose(tr.position[-1], tr.reference[-1], atol=1e-3)
    np.testing.assert_allclose(tr.velocity[-1], 0.0, atol=1e-3)


def test_bad_parameters_are_refused():
    with pytest.raises(InvalidInputError):
        PreviewParams(0.0)
    with pytest.raises(InvalidInputError):
        PreviewParams(Z_C, r_input=0.0)


def test_the_cart_table_matrices_are_the_papers():
    a, b, c = cart_table(0.8, 0.01, 9.8)
    np.testing.assert_allclose(a, [[1, 0.01, 5e-5], [0, 1, 0.01], [0, 0, 1]])
    np.testing.assert_allclose(b.ravel(), [1e-6 / 6, 5e-5, 0.01])
    np.testing.assert_allclose(c.ravel(), [1, 0, -0.8 / 9.8])
