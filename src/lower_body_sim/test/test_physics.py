"""The pybullet "hardware": the drive train of Eq. 14, torque limits and passive holding.

Open-loop yaw step, analytic solution (Eq. 14 with constant τ, leg straight, no gravity):

    J q̈ + Bt q̇ = τ,  J = M_yaw,yaw(q0) + η² I_a,  Bt = B + η² B_a
    q(t) = (τ/Bt) (t − (J/Bt)(1 − e^{−Bt t/J})),  v(t) = (τ/Bt)(1 − e^{−Bt t/J}).

Tolerance. pybullet integrates with semi-implicit Euler, v₊ = v + h q̈(q, v), q₊ = q + h v₊.
For this linear ODE its first-order global error is (a = Bt/J, h = dt)

    e(t) = (h/2) [v(t) + (τ/Bt)(1 − e^{−at}(1 + at))]:

the first term because q sums the end-of-step velocities (a right Riemann sum), the second
because the forward-Euler velocity decays as (1 − ha)^k instead of e^{−akh}. With the
numbers below e(0.5 s) = 3.2e-3 rad, 0.24 % of q(0.5 s); the other joints, free with zero
torque, react to the yaw motion through the off-axis foot mass (M_yaw,roll ≠ 0) and add
about 0.06 %. A relative bound of 1e-2 therefore holds with a 3× margin, while leaving out
η² I_a (J 15× smaller) or the damping would miss it by orders of magnitude. With the other
joints held still the only difference to the analytic solution is e(t) itself, checked to
5 %, and the simulation equals the exact discrete recursion to 1e-6 relative.
"""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pinocchio as pin
import pytest
from lower_body_description.actuators import ActuatorParams, load_actuators
from lower_body_description.paths import urdf_path
from lower_body_description.robot_model import build_pinocchio_model
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_sim.physics import PybulletLowerBody

DT = 1e-3
YAW = ALL_JOINTS.index('right_hip_yaw')
KNEE = ALL_JOINTS.index('right_knee_pitch')
TAU_YAW = 2.0        # N·m: q(0.5 s) ≈ 1.35 rad stays inside the yaw limit (2.0 rad)
STEPS = 500          # 0.5 s


@pytest.fixture(scope='module')
def actuators() -> dict[str, ActuatorParams]:
    return load_actuators()


@pytest.fixture()
def sim_zero_g(actuators: dict) -> Iterator[PybulletLowerBody]:
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT, gravity_m_s2=0.0) as sim:
        yield sim


def _yaw_inertia_at_home() -> float:
    model, data = build_pinocchio_model()
    return float(pin.crba(model, data, np.zeros(10))[YAW, YAW])


def _run_yaw_step(sim: PybulletLowerBody, tau: float, steps: int) -> np.ndarray:
    command = np.zeros(10)
    command[YAW] = tau
    out = np.empty(steps)
    for k in range(steps):
        sim.step(command)
        out[k] = sim.read()[0][YAW]
    return out


def _analytic(tau: float, inertia: float, damping: float,
              t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    decay = 1.0 - np.exp(-damping * t / inertia)
    return (tau / damping * (t - inertia / damping * decay), tau / damping * decay)


def _euler_error(tau: float, inertia: float, damping: float, t: np.ndarray) -> np.ndarray:
    a = damping / inertia
    v = tau / damping * (1.0 - np.exp(-a * t))
    return DT / 2 * (v + tau / damping * (1.0 - np.exp(-a * t) * (1.0 + a * t)))


def test_yaw_step_follows_eq14_with_reflected_rotor(sim_zero_g: PybulletLowerBody,
                                                    actuators: dict) -> None:
    yaw = actuators['right_hip_yaw']
    inertia = _yaw_inertia_at_home() + yaw.reflected_inertia_kg_m2
    damping = yaw.reflected_damping_nm_s_rad
    t = DT * np.arange(1, STEPS + 1)
    q_exact, _ = _analytic(TAU_YAW, inertia, damping, t)
    q_sim = _run_yaw_step(sim_zero_g, TAU_YAW, STEPS)
    assert np.max(np.abs(q_sim - q_exact)) <= 1e-2 * q_exact[-1]
    # and it is really the drive train: bare link inertia or no damping are far off
    q_bare, _ = _analytic(TAU_YAW, inertia - yaw.reflected_inertia_kg_m2, damping, t)
    q_undamped = TAU_YAW * t ** 2 / (2 * inertia)
    assert abs(q_bare[-1] - q_sim[-1]) > 0.5 * q_sim[-1]
    assert abs(q_undamped[-1] - q_sim[-1]) > 0.1 * q_sim[-1]


def test_yaw_step_with_other_joints_held_is_the_exact_euler_recursion(
        sim_zero_g: PybulletLowerBody, actuators: dict) -> None:
    yaw = actuators['right_hip_yaw']
    inertia = _yaw_inertia_at_home() + yaw.reflected_inertia_kg_m2
    damping = yaw.reflected_damping_nm_s_rad
    sim_zero_g.hold_passive([j for j in ALL_JOINTS if j != 'right_hip_yaw'])
    q_sim = _run_yaw_step(sim_zero_g, TAU_YAW, STEPS)
    q = v = 0.0
    recursion = np.empty(STEPS)
    for k in range(STEPS):
        v += DT * (TAU_YAW - damping * v) / inertia
        q += DT * v
        recursion[k] = q
    assert q_sim == pytest.approx(recursion, rel=1e-6)
    t = DT * np.arange(1, STEPS + 1)
    q_exact, _ = _analytic(TAU_YAW, inertia, damping, t)
    predicted = _euler_error(TAU_YAW, inertia, damping, t)
    assert (q_sim - q_exact)[-1] == pytest.approx(predicted[-1], rel=0.05)


def test_without_rotor_model_the_bare_link_responds(actuators: dict) -> None:
    """rotor_model=False: τ acts on M_yaw,yaw alone, q = τ h² n(n+1)/(2 M) (Euler, no B)."""
    tau, steps = 0.05, 200
    inertia = _yaw_inertia_at_home()
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT, gravity_m_s2=0.0,
                           rotor_model=False) as sim:
        sim.hold_passive([j for j in ALL_JOINTS if j != 'right_hip_yaw'])
        q_bare = _run_yaw_step(sim, tau, steps)
    n = np.arange(1, steps + 1)
    # 1e-4: the held joints' position motors are stiff constraints, not rigid ones, and the
    # bare yaw link is strongly coupled to the roll joint (M_yaw,roll > M_yaw,yaw)
    assert q_bare == pytest.approx(tau / inertia * DT ** 2 * n * (n + 1) / 2, rel=1e-4)
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT, gravity_m_s2=0.0) as sim:
        sim.hold_passive([j for j in ALL_JOINTS if j != 'right_hip_yaw'])
        q_geared = _run_yaw_step(sim, tau, steps)
    full = inertia + actuators['right_hip_yaw'].reflected_inertia_kg_m2
    assert q_bare[-1] / q_geared[-1] > 0.9 * full / inertia      # ≈ 15× faster


def test_over_limit_command_is_clamped_to_peak_torque(actuators: dict) -> None:
    peak = actuators['right_knee_pitch'].peak_torque_nm
    start = {'right_hip_pitch': -0.3, 'right_knee_pitch': 1.0}
    runs = []
    for command_nm in (10 * peak, peak):
        with PybulletLowerBody(urdf_path(), actuators, dt_s=DT,
                               initial_positions=start) as sim:
            command = np.zeros(10)
            command[KNEE] = command_nm
            result = sim.step(command)
            runs.append(sim.read())
            assert result.applied_nm[KNEE] == pytest.approx(peak)
            assert result.clamped[KNEE] == (command_nm > peak)
            assert not np.delete(result.clamped, KNEE).any()
    (q_a, v_a), (q_b, v_b) = runs
    assert np.array_equal(q_a, q_b) and np.array_equal(v_a, v_b)   # same physics
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT) as sim:
        result = sim.step(np.full(10, -1e4))
        assert result.clamped.all()
        assert result.applied_nm == pytest.approx(
            [-actuators[j].peak_torque_nm for j in ALL_JOINTS])


def test_free_fall_matches_pinocchio_aba_with_armature(actuators: dict) -> None:
    """No torque, gravity on: the leg swings from a bent pose like Pinocchio's ABA with
    model.armature = η² I_a and damping −D q̇, integrated with the same semi-implicit Euler."""
    arm = {j: a.reflected_inertia_kg_m2 for j, a in actuators.items()}
    damping = np.array([actuators[j].reflected_damping_nm_s_rad for j in ALL_JOINTS])
    model, data = build_pinocchio_model(armature=arm)
    bare, bare_data = build_pinocchio_model()
    start = {'right_hip_pitch': -0.6, 'right_knee_pitch': 0.5, 'left_ankle_pitch': 0.3}
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT, initial_positions=start) as sim:
        q, v = sim.read()
        q_bare, v_bare = q.copy(), v.copy()
        for _ in range(200):
            sim.step(np.zeros(10))
            v = v + DT * pin.aba(model, data, q, v, -damping * v)
            q = q + DT * v
            v_bare = v_bare + DT * pin.aba(bare, bare_data, q_bare, v_bare, np.zeros(10))
            q_bare = q_bare + DT * v_bare
        q_sim, v_sim = sim.read()
    hip = ALL_JOINTS.index('right_hip_pitch')
    assert q_sim[hip] - start['right_hip_pitch'] > 0.05              # it did fall
    assert q_sim == pytest.approx(q, abs=1e-9)
    assert v_sim == pytest.approx(v, abs=1e-8)
    assert abs(q_bare[hip] - q_sim[hip]) > 0.05                       # the rotor matters


def test_prepared_shaping_is_the_one_of_the_state_it_is_applied_in(actuators: dict) -> None:
    """prepare() (the sim calls it while the slaves compute) changes nothing: with it
    before every step, and across a reset and a hold after it, the states stay
    bit-identical to a twin that never prepares."""
    rng = np.random.default_rng(7)
    start = {'right_hip_pitch': -0.4, 'right_knee_pitch': 0.7}
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT, initial_positions=start) as a, \
            PybulletLowerBody(urdf_path(), actuators, dt_s=DT, initial_positions=start) as b:
        for k in range(300):
            tau = rng.normal(0.0, 20.0, 10)
            a.prepare()
            if k == 100:  # prepared, then the state is replaced: the terms must be redone
                for sim in (a, b):
                    sim.reset(start | {'left_knee_pitch': 0.3}, np.full(10, 0.5))
            if k == 200:  # prepared, then other joints are driven
                for sim in (a, b):
                    sim.hold_passive(['right_ankle_pitch'])
            a.step(tau)
            b.step(tau)
            for x, y in zip(a.read(), b.read()):
                assert x.tobytes() == y.tobytes(), k


def test_hold_passive_keeps_joints_against_gravity(actuators: dict) -> None:
    start = {'left_hip_pitch': -0.5, 'left_knee_pitch': 0.8}
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT, initial_positions=start) as sim:
        left = [j for j in ALL_JOINTS if j.startswith('left_')]
        sim.hold_passive(left, start | {'left_ankle_pitch': 0.0})
        assert sim.passive == tuple(left)
        for _ in range(500):
            result = sim.step(np.full(10, 1.0))          # commands to held joints are ignored
        q, _ = sim.read()
        assert not result.applied_nm[5:].any()
        for j in left:
            assert q[ALL_JOINTS.index(j)] == pytest.approx(start.get(j, 0.0), abs=5e-3), j
        sim.release(left)
        assert sim.passive == ()


def test_reset_read_and_bad_input(sim_zero_g: PybulletLowerBody) -> None:
    q0 = np.linspace(-0.3, 0.3, 10)
    sim_zero_g.reset(q0, np.full(10, 0.1))
    q, v = sim_zero_g.read()
    assert q == pytest.approx(q0) and v == pytest.approx(np.full(10, 0.1))
    sim_zero_g.reset({'left_knee_pitch': 1.2})
    q, v = sim_zero_g.read()
    assert q[ALL_JOINTS.index('left_knee_pitch')] == 1.2 and np.count_nonzero(q) == 1
    assert sim_zero_g.joint_names == ALL_JOINTS
    with pytest.raises(InvalidInputError):
        sim_zero_g.step(np.full(9, 0.0))
    with pytest.raises(InvalidInputError):
        sim_zero_g.step(np.array([np.nan] + [0.0] * 9))


def test_independent_clients(actuators: dict) -> None:
    with PybulletLowerBody(urdf_path(), actuators, initial_positions={'right_knee_pitch': 1.0}
                           ) as a, PybulletLowerBody(urdf_path(), actuators) as b:
        a.step(np.zeros(10))
        assert b.read()[0][KNEE] == 0.0 and a.read()[0][KNEE] != 0.0


_C_BUILT = pytest.mark.skipif(__import__('lower_body_sim.physics', fromlist=['_shaping'])
                              ._shaping is None, reason='_shaping not built')


@_C_BUILT
@pytest.mark.parametrize('passive', [(), ('right_ankle_pitch', 'left_hip_yaw')],
                         ids=['all driven', 'two held'])
def test_the_shaping_in_c_is_the_numpy_shaping(actuators: dict, passive) -> None:
    """_shaping.c (K, c by Cholesky of M_dd + A, K τ + c, the limit, the readings) against
    the numpy reference (inverse, fancy indexing) over random states and commands: the same
    terms to rounding, the same limited commands to the bit, the same motion over 300
    steps."""
    rng = np.random.default_rng(11)
    start = {'right_hip_pitch': -0.5, 'right_knee_pitch': 0.9, 'left_knee_pitch': 0.4}
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT, initial_positions=start) as c, \
            PybulletLowerBody(urdf_path(), actuators, dt_s=DT, initial_positions=start) as ref:
        ref._c = None
        assert c._c is not None
        for sim in (c, ref):
            sim.hold_passive(passive)
        for k in range(300):
            if k % 50 == 0:  # a random state: the terms at it must agree
                q = rng.uniform(-0.6, 0.6, 10)
                v = rng.normal(0.0, 2.0, 10)
                for sim in (c, ref):
                    sim.reset(q, v)
                    sim.hold_passive(passive)
                c.prepare()
                ref.prepare()
                for x, y in zip((c.cache.k, c.cache.c), (ref.cache.k, ref.cache.c)):
                    np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
                for x, y in zip(c.read(), ref.read()):
                    assert x.tobytes() == y.tobytes()
            tau = rng.normal(0.0, 30.0, 10) * rng.choice([1.0, 10.0], 10)  # some clamped
            a, b = c.step(tau), ref.step(tau)
            assert a.applied_nm.tobytes() == b.applied_nm.tobytes()  # the limit, to the bit
            assert np.array_equal(a.clamped, b.clamped)
            for x, y in zip(c.read(), ref.read()):
                np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)


@_C_BUILT
def test_the_c_shaping_refuses_bad_arrays_and_a_matrix_that_is_not_positive_definite():
    from lower_body_sim import _shaping

    d = np.arange(2)
    k, c = np.empty((2, 2)), np.empty(2)
    ok = _shaping.terms(np.eye(3), np.zeros(3), np.zeros(3), d, np.ones(2), np.ones(2), k, c)
    assert ok is True
    np.testing.assert_allclose(k, np.eye(2) / 2)        # M (M + I)^-1 with M = I
    assert _shaping.terms(-np.eye(3), np.zeros(3), np.zeros(3), d, np.zeros(2), np.ones(2),
                          k, c) is False               # M + A not positive definite
    with pytest.raises(TypeError):
        _shaping.terms(np.eye(3, dtype=np.float32), np.zeros(3), np.zeros(3), d, np.ones(2),
                       np.ones(2), k, c)
    with pytest.raises(ValueError):
        _shaping.terms(np.eye(3), np.zeros(2), np.zeros(3), d, np.ones(2), np.ones(2), k, c)
    with pytest.raises(IndexError):
        _shaping.apply(k, c, np.zeros(3), np.array([0, 7]), np.empty(2))


@_C_BUILT
def test_the_c_limit_is_numpys_on_every_boundary_and_refuses_non_finite_commands():
    """_shaping.limit against the numpy reference (np.minimum(np.maximum(...)), zero where
    passive, clamped only where driven), bit for bit, on values at, just beyond and far
    beyond the limits, signed zeros and subnormals; a NaN or an infinity anywhere makes it
    return False and write nothing (step() then raises InvalidInputError)."""
    from lower_body_sim import _shaping

    hi = np.array([10.0, 10.0, 5.0, 5.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0])
    lo = -hi
    driven = np.array([True] * 6 + [False, True, False, True])
    edge = [10.0, -10.0, np.nextafter(5.0, 6.0), -np.nextafter(5.0, 6.0), 0.0, -0.0, 5e-324,
            -1e300, 1e300, np.nextafter(3.0, 0.0)]
    rng = np.random.default_rng(3)
    for tau in [np.array(edge)] + [rng.normal(0.0, 8.0, 10) for _ in range(200)]:
        limited, clamped = np.empty(10), np.empty(10, bool)
        assert _shaping.limit(tau, lo, hi, driven, limited, clamped) is True
        ref = np.minimum(np.maximum(tau, lo), hi)
        ref_clamped = (ref != tau) & driven
        ref[~driven] = 0.0
        assert limited.tobytes() == ref.tobytes()
        assert np.array_equal(clamped, ref_clamped)
    for bad in (np.nan, np.inf, -np.inf):
        tau = np.zeros(10)
        tau[7] = bad
        limited, clamped = np.full(10, 7.0), np.zeros(10, bool)
        assert _shaping.limit(tau, lo, hi, driven, limited, clamped) is False
        assert (limited == 7.0).all() and not clamped.any()
    with pytest.raises(TypeError):
        _shaping.limit(np.zeros(10), lo, hi, driven.astype(float), np.empty(10),
                       np.empty(10, bool))
    with pytest.raises(ValueError):
        _shaping.limit(np.zeros(9), lo, hi, driven, np.empty(10), np.empty(10, bool))
