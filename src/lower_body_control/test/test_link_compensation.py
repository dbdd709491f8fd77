"""The sag compensation: θ_d = q_d + K⁻¹ g(q_d) and its rates, and how the planner sends it
(link_compensation.py, planner.py)."""
import numpy as np
import pytest
from lower_body_control.dynamics import RigidBodyDynamics
from lower_body_control.gain_design import link_stiffness
from lower_body_control.link_compensation import SagCompensation
from lower_body_control.planner import HoldTask, Planner, ServoModel
from lower_body_control.trajectory import paper_experiment
from lower_body_description.actuators import load_actuators
from lower_body_msgs_py.joints import ALL_JOINTS, leg_joints

MS = 1_000_000
JOINTS = tuple(leg_joints('right'))
IDX = [ALL_JOINTS.index(j) for j in JOINTS]


@pytest.fixture(scope='module')
def dynamics():
    return RigidBodyDynamics.from_urdf()


@pytest.fixture(scope='module')
def comp(dynamics):
    return SagCompensation(JOINTS, RigidBodyDynamics.from_urdf())


def _posture(q_driven) -> np.ndarray:
    q = np.zeros(len(ALL_JOINTS))
    q[IDX] = q_driven
    return q


def test_the_offset_is_the_gravity_torque_over_the_sims_stiffness(comp, dynamics):
    recs = load_actuators(joints=list(JOINTS))
    k = np.array([link_stiffness(recs[j]) for j in JOINTS])
    # the ankle's soft spring: k = ω_res² M_max = 254.0² × 0.0025895 ≈ 167 N·m/rad
    assert k[JOINTS.index('right_ankle_pitch')] == pytest.approx(167.0, abs=0.5)
    zero = np.zeros(len(JOINTS))
    sag, v, a = comp.offsets(np.zeros(len(ALL_JOINTS)), zero, zero, zero)
    # straight leg: the foot (0.5075 kg) 0.04 m ahead of the ankle's axis, 1.19 mrad
    ankle = JOINTS.index('right_ankle_pitch')
    assert sag[ankle] == pytest.approx(-0.5075 * 9.81 * 0.04 / k[ankle], rel=1e-3)
    assert abs(sag[ankle]) == pytest.approx(1.19e-3, abs=0.005e-3)
    assert np.all(v == 0.0) and np.all(a == 0.0)  # at rest: no rates
    q = np.array([0.05, 0.1, -0.4, 0.7, -0.3])
    sag, _, _ = comp.offsets(_posture(q), q, zero, zero)
    assert sag == pytest.approx(dynamics.gravity(_posture(q))[IDX] / k, rel=1e-12)


def test_the_rates_are_the_offsets_derivatives_along_the_paper_motion(comp):
    """θ̇_d − q̇_d and θ̈_d − q̈_d are d/dt and d²/dt² of the offset (central differences of
    the offset along the trajectory, 1 ms apart)."""
    traj = paper_experiment(joints=JOINTS)
    h = 1e-3
    for t in (0.7, 1.9, 2.5, 3.6):
        s = [comp.offsets(_posture(q), q, v, a)
             for q, v, a in (traj.sample(t + d * h) for d in (-1, 0, 1))]
        v_fd = (s[2][0] - s[0][0]) / (2 * h)
        a_fd = (s[2][0] - 2 * s[1][0] + s[0][0]) / h ** 2
        assert s[1][1] == pytest.approx(v_fd, rel=1e-4, abs=1e-9)
        assert s[1][2] == pytest.approx(a_fd, rel=1e-3, abs=2e-8)
        assert np.max(np.abs(s[1][2])) > 1e-4  # the motion does move the offset


def _planner(mode, dynamics, comp, q_hold):
    p = Planner(JOINTS, mode, 5 * MS, ServoModel.of_slaves(JOINTS, mode), dynamics, comp)
    p.run(HoldTask(np.asarray(q_hold, float)), 0, 'hold')
    return p


def test_the_set_points_carry_the_motor_reference_and_ctc_refuses_it(comp, dynamics):
    """ppd sends θ_d = q_d + g(q_d)/k (no feed-forward); a hold keeps the link's posture.
    ctc's rigid-body law assumes stiff joints: the planner refuses the compensation there."""
    q_d = np.array([0.05, 0.1, -0.4, 0.7, -0.3])
    sag = comp.offsets(_posture(q_d), q_d, np.zeros(5), np.zeros(5))[0]
    assert np.max(np.abs(sag)) > 1e-3
    p = _planner('ppd', dynamics, comp, q_d)
    sps = p.setpoints(0, _posture(q_d + sag), np.zeros(len(ALL_JOINTS)))
    assert [sp.position_rad for sp in sps] == pytest.approx(list(q_d + sag), abs=1e-15)
    assert all(sp.velocity_rad_s == 0.0 and sp.feedforward_nm == 0.0 for sp in sps)
    assert np.array_equal(p.last_desired, q_d)
    with pytest.raises(ValueError, match='ppd'):
        _planner('ctc', dynamics, comp, q_d)


def test_without_compensation_the_set_points_are_unchanged(dynamics):
    q_d = np.array([0.05, 0.1, -0.4, 0.7, -0.3])
    state = _posture(q_d + 0.01), np.full(len(ALL_JOINTS), 0.02)
    for mode in ('ppd', 'ctc'):
        plain = Planner(JOINTS, mode, 5 * MS, ServoModel.of_slaves(JOINTS, mode), dynamics)
        off = _planner(mode, dynamics, None, q_d)
        plain.run(HoldTask(q_d), 0, 'hold')
        assert plain.setpoints(5 * MS, *state) == off.setpoints(5 * MS, *state)
