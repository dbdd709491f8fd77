"""The CoM trajectory by ZMP preview control on the cart-table model.

S. Kajita, F. Kanehiro, K. Kaneko, K. Fujiwara, K. Harada, K. Yokoi, H. Hirukawa, "Biped
walking pattern generation by using preview control of zero-moment point", ICRA 2003
(their Eq. 1-16), after the preview servo of T. Katayama, T. Ohki, T. Inoue, T. Kato,
"Design of an optimal controller for a discrete-time system subject to previewable demand",
Int. J. Control 41(3), 1985.

**Cart-table model** (one per horizontal axis; the CoM at constant height z_c, the linear
inverted pendulum): state x = (x, ẋ, ẍ), input the jerk u, sampling period T::

    x(k+1) = A x(k) + B u(k),   A = [[1, T, T²/2], [0, 1, T], [0, 0, 1]],
                                B = (T³/6, T²/2, T),
    p(k)   = C x(k),            C = (1, 0, −z_c/g)          (the ZMP: p = x − (z_c/g) ẍ)

**Preview servo.** The incremental system x̃(k) = (e(k), Δx(k)), e = p − p_ref::

    Ã = [[1, C A], [0, A]],   B̃ = (C B, B),   Ĩ = (1, 0, 0, 0),   F̃ = (C A; A),

minimises J = Σ Q_e e² + Δxᵀ Q_x Δx + R Δu². With P̃ the solution of the discrete
algebraic Riccati equation of (Ã, B̃, Q̃ = diag(Q_e, Q_x), R) and W = (R + B̃ᵀ P̃ B̃)⁻¹::

    u(k) = −G_I Σ_{i≤k} e(i) − G_x x(k) − Σ_{j=1..N} G_p(j) p_ref(k + j)
    G_I = W B̃ᵀ P̃ Ĩ,   G_x = W B̃ᵀ P̃ F̃,
    G_p(1) = −G_I,     G_p(j) = W B̃ᵀ X̃(j − 1),   X̃(1) = −Ã_cᵀ P̃ Ĩ,   X̃(j) = Ã_cᵀ X̃(j − 1),
    Ã_c = Ã − B̃ W B̃ᵀ P̃ Ã.

The Riccati equation is solved by the structure-preserving doubling algorithm (E. K.-W.
Chu, H.-Y. Fan, W.-W. Lin, "A structure-preserving doubling algorithm for continuous-time
algebraic Riccati equations", Linear Algebra Appl. 396, 2005, its discrete-time form):
quadratic convergence, numpy only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from lower_body_control.walking.standing import GRAVITY_M_S2
from lower_body_msgs_py.errors import InvalidInputError


def solve_dare(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
               tol: float = 1e-14, max_iter: int = 100) -> np.ndarray:
    """P = Aᵀ P A − Aᵀ P B (R + Bᵀ P B)⁻¹ Bᵀ P A + Q, the stabilising solution (doubling:
    A_k, G_k → 0-stable iterates, H_k → P)."""
    a_k, g_k, h_k = a.copy(), b @ np.linalg.solve(r, b.T), q.copy()
    eye = np.eye(a.shape[0])
    for _ in range(max_iter):
        w = np.linalg.inv(eye + g_k @ h_k)
        a_next = a_k @ w @ a_k
        g_next = g_k + a_k @ w @ g_k @ a_k.T
        h_next = h_k + a_k.T @ h_k @ w @ a_k
        done = np.linalg.norm(h_next - h_k) <= tol * max(np.linalg.norm(h_next), 1.0)
        a_k, g_k, h_k = a_next, 0.5 * (g_next + g_next.T), 0.5 * (h_next + h_next.T)
        if done:
            return h_k
    raise InvalidInputError('the Riccati iteration did not converge (is the system '
                            'stabilisable and the weights positive?)')


@dataclass(frozen=True)
class PreviewParams:
    """Preview control parameters: ``com_height_m`` z_c (the standing CoM height,
    :attr:`standing.StandingGeometry.com_height_m`); ``dt_s`` T (the master's task period);
    ``preview_s`` the horizon N T; the weights Q_e (ZMP error), Q_x (state increments, a
    multiple of the identity) and R (jerk increments)."""

    com_height_m: float
    dt_s: float = 0.005
    preview_s: float = 1.6
    q_error: float = 1.0
    q_state: float = 0.0
    r_input: float = 1e-6
    gravity_m_s2: float = GRAVITY_M_S2

    def __post_init__(self) -> None:
        values = (self.com_height_m, self.dt_s, self.preview_s, self.q_error, self.q_state,
                  self.r_input, self.gravity_m_s2)
        if not (all(math.isfinite(v) for v in values) and self.com_height_m > 0
                and self.dt_s > 0 and self.preview_s >= self.dt_s and self.q_error > 0
                and self.q_state >= 0 and self.r_input > 0 and self.gravity_m_s2 > 0):
            raise InvalidInputError(f'bad preview parameters {self}')

    @property
    def horizon_steps(self) -> int:
        """N, the number of previewed samples."""
        return int(round(self.preview_s / self.dt_s))


def cart_table(com_height_m: float, dt_s: float,
               gravity_m_s2: float = GRAVITY_M_S2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the discrete cart-table model (jerk input, ZMP output)."""
    t = dt_s
    a = np.array([[1.0, t, t * t / 2.0], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
    b = np.array([[t ** 3 / 6.0], [t * t / 2.0], [t]])
    c = np.array([[1.0, 0.0, -com_height_m / gravity_m_s2]])
    return a, b, c


@dataclass(frozen=True)
class ComTrajectory:
    """The CoM's horizontal motion at ``t_s`` (n,): ``position``, ``velocity``,
    ``acceleration`` (n, axes) [m, m/s, m/s²], the cart-table ZMP ``zmp`` and the
    ``reference`` it tracks (n, axes) [m]."""

    t_s: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    zmp: np.ndarray
    reference: np.ndarray


class PreviewController:
    """The preview servo of :class:`PreviewParams`: its gains, and CoM trajectories."""

    def __init__(self, params: PreviewParams):
        self.params = p = params
        self.a, self.b, self.c = a, b, c = cart_table(p.com_height_m, p.dt_s, p.gravity_m_s2)
        a_t = np.block([[np.ones((1, 1)), c @ a], [np.zeros((3, 1)), a]])
        b_t = np.vstack([c @ b, b])
        i_t = np.array([[1.0], [0.0], [0.0], [0.0]])
        f_t = np.vstack([c @ a, a])
        q_t = np.diag([p.q_error, p.q_state, p.q_state, p.q_state])
        r = np.array([[p.r_input]])
        self.riccati = pt = solve_dare(a_t, b_t, q_t, r)
        w = np.linalg.inv(r + b_t.T @ pt @ b_t)
        self.gain_integral = float((w @ b_t.T @ pt @ i_t)[0, 0])
        self.gain_state = (w @ b_t.T @ pt @ f_t).ravel()
        a_c = a_t - b_t @ w @ b_t.T @ pt @ a_t
        gains = np.empty(p.horizon_steps)
        gains[0] = -self.gain_integral
        x_j = -a_c.T @ pt @ i_t
        for j in range(1, p.horizon_steps):
            gains[j] = (w @ b_t.T @ x_j)[0, 0]
            x_j = a_c.T @ x_j
        self.gain_preview = gains
        self._augmented = (a_t, b_t, q_t, r)

    def run(self, reference: np.ndarray, initial_state: np.ndarray | None = None,
            ) -> ComTrajectory:
        """The CoM trajectory tracking ``reference`` (n, axes) [m], sampled every T from
        t = 0; the reference is held at its last value beyond its end for the preview.
        ``initial_state`` (3, axes): (x, ẋ, ẍ) at t = 0, default at rest on the first
        reference point."""
        ref = np.asarray(reference, float)
        if ref.ndim == 1:
            ref = ref[:, None]
        n, axes = ref.shape
        if n < 1 or not np.all(np.isfinite(ref)):
            raise InvalidInputError('the ZMP reference needs at least one finite sample')
        x = np.zeros((3, axes))
        x[0] = ref[0]
        if initial_state is not None:
            x = np.array(initial_state, float).reshape(3, axes)
        horizon = self.params.horizon_steps
        padded = np.vstack([ref, np.repeat(ref[-1:], horizon, axis=0)])
        states = np.empty((n, 3, axes))
        error_sum = np.zeros(axes)
        for k in range(n):
            states[k] = x
            error_sum += (self.c @ x)[0] - ref[k]
            preview = self.gain_preview @ padded[k + 1:k + 1 + horizon]
            u = -self.gain_integral * error_sum - self.gain_state @ x - preview
            x = self.a @ x + self.b @ u[None, :]
        zmp = np.einsum('j,kja->ka', self.c[0], states)
        return ComTrajectory(np.arange(n) * self.params.dt_s, states[:, 0], states[:, 1],
                             states[:, 2], zmp, ref)
