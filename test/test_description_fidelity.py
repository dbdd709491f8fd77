"""The description is one robot: URDF, Pinocchio, pybullet and the actuator YAML agree.

* joint order is ALL_JOINTS in Pinocchio and pybullet;
* limits, link masses and rigid-body inverse dynamics agree between the two engines;
* the simulator's drive train ("armature by torque shaping", lower_body_sim.physics) is
  Pinocchio with ``model.armature = η² I_a`` plus the damping D q̇ (paper Eq. 14);
* the YAML's inertia survey and effort limits follow from the URDF and the actuators.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from lower_body_description.actuators import ActuatorParams, load_actuators
from lower_body_description.inertia_survey import survey_inertia
from lower_body_description.limits import load_joint_limits
from lower_body_description.paths import urdf_path
from lower_body_description.robot_model import build_pinocchio_model
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_sim.physics import PybulletLowerBody, _pybullet

p = _pybullet()
G = 9.81
N_STATES = 100
DT = 1e-3


@pytest.fixture(scope='module')
def actuators() -> dict[str, ActuatorParams]:
    return load_actuators()


@pytest.fixture(scope='module')
def bullet() -> Iterator[tuple[int, int]]:
    cid = p.connect(p.DIRECT)
    body = p.loadURDF(str(urdf_path()), useFixedBase=True, physicsClientId=cid,
                      flags=p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MERGE_FIXED_LINKS)
    p.setGravity(0, 0, -G, physicsClientId=cid)
    yield cid, body
    p.disconnect(physicsClientId=cid)


@pytest.fixture(scope='module')
def rigid() -> tuple[Any, Any]:
    return build_pinocchio_model()


def _states(model: Any, n: int, seed: int, margin: float = 0.0) -> Iterator[tuple]:
    rng = np.random.default_rng(seed)
    lo, hi = model.lowerPositionLimit + margin, model.upperPositionLimit - margin
    for _ in range(n):
        yield rng.uniform(lo, hi), rng.normal(0.0, 1.0, 10), rng.normal(0.0, 3.0, 10)


def test_joint_order_is_all_joints_in_both_engines(rigid: tuple, bullet: tuple) -> None:
    model, _ = rigid
    raw = pin.buildModelFromUrdf(str(urdf_path()))           # without our wrapper, too
    assert tuple(raw.names[1:]) == ALL_JOINTS == tuple(model.names[1:])
    cid, body = bullet
    names = tuple(p.getJointInfo(body, i, physicsClientId=cid)[1].decode()
                  for i in range(p.getNumJoints(body, physicsClientId=cid)))
    assert names == ALL_JOINTS
    assert all(p.getJointInfo(body, i, physicsClientId=cid)[2] == p.JOINT_REVOLUTE
               for i in range(10))


def test_limits_agree_urdf_pinocchio_pybullet(rigid: tuple, bullet: tuple) -> None:
    model, _ = rigid
    cid, body = bullet
    limits = load_joint_limits()
    for i, name in enumerate(ALL_JOINTS):
        info = p.getJointInfo(body, i, physicsClientId=cid)
        lim = limits[name]
        expected = (lim.lower_rad, lim.upper_rad, lim.effort_nm, lim.velocity_rad_s)
        assert info[8:12] == pytest.approx(expected, rel=1e-12), name
        assert (model.lowerPositionLimit[i], model.upperPositionLimit[i], model.effortLimit[i],
                model.velocityLimit[i]) == pytest.approx(expected, rel=1e-12), name


def test_link_masses_agree_and_total_is_a_small_humanoid(rigid: tuple, bullet: tuple) -> None:
    model, _ = rigid
    cid, body = bullet
    for i in range(10):
        assert p.getDynamicsInfo(body, i, physicsClientId=cid)[0] == pytest.approx(
            model.inertias[i + 1].mass, rel=1e-12)
    root = ET.parse(urdf_path()).getroot()
    urdf_total = sum(float(m.get('value')) for m in root.iter('mass'))
    pin_total = sum(inertia.mass for inertia in model.inertias)   # pelvis is in inertias[0]
    assert pin_total == pytest.approx(urdf_total, rel=1e-12)
    assert 30.0 <= urdf_total <= 40.0
    leg = sum(model.inertias[i].mass for i in range(1, 6))
    assert 6.0 <= leg <= 8.0


def test_rnea_equals_pybullet_inverse_dynamics(rigid: tuple, bullet: tuple) -> None:
    model, data = rigid
    cid, body = bullet
    worst = 0.0
    for q, v, a in _states(model, N_STATES, seed=1):
        tau_pin = pin.rnea(model, data, q, v, a)
        tau_bullet = np.array(p.calculateInverseDynamics(body, q.tolist(), v.tolist(),
                                                         a.tolist(), physicsClientId=cid))
        worst = max(worst, float(np.abs(tau_pin - tau_bullet).max()))
    assert worst <= 1e-6


def test_pinocchio_41_rnea_and_aba_include_armature(actuators: dict) -> None:
    """So the rotor term needs no explicit A q̈ on the Pinocchio side."""
    arm = np.array([actuators[j].reflected_inertia_kg_m2 for j in ALL_JOINTS])
    model0, data0 = build_pinocchio_model()
    model, data = build_pinocchio_model(armature=dict(zip(ALL_JOINTS, arm, strict=True)))
    assert np.array_equal(model.armature, arm)
    for q, v, a in _states(model, 5, seed=2):
        tau0 = pin.rnea(model0, data0, q, v, a)
        assert pin.rnea(model, data, q, v, a) == pytest.approx(tau0 + arm * a, abs=1e-12)
        assert pin.aba(model, data, q, v, tau0 + arm * a) == pytest.approx(a, abs=1e-9)


def test_simulated_drive_train_is_pinocchio_with_armature(actuators: dict) -> None:
    """Torque shaping: one pybullet step realises q̈ with τ = RNEA_armature(q, q̇, q̈) + D q̇.

    q̈ is read back from the semi-implicit Euler step, q̈ = (v₊ − v)/dt; states keep 0.05 rad
    from the limits so that no joint-limit constraint acts.
    """
    arm = {j: a.reflected_inertia_kg_m2 for j, a in actuators.items()}
    damping = np.array([actuators[j].reflected_damping_nm_s_rad for j in ALL_JOINTS])
    peak = np.array([actuators[j].peak_torque_nm for j in ALL_JOINTS])
    model, data = build_pinocchio_model(armature=arm)
    rng = np.random.default_rng(3)
    worst = 0.0
    with PybulletLowerBody(urdf_path(), actuators, dt_s=DT, gravity_m_s2=G) as sim:
        for q, v, _ in _states(model, N_STATES, seed=4, margin=0.05):
            tau = rng.uniform(-0.5, 0.5, 10) * peak
            sim.reset(q, v)
            result = sim.step(tau)
            assert not result.clamped.any()
            q1, v1 = sim.read()
            qdd = (v1 - v) / DT
            assert q1 == pytest.approx(q + DT * v1, abs=1e-12)
            tau_model = pin.rnea(model, data, q, v, qdd) + damping * v
            worst = max(worst, float(np.abs(tau_model - tau).max()))
    assert worst <= 1e-6


def test_yaml_inertias_match_a_fresh_survey(actuators: dict) -> None:
    survey = survey_inertia()
    for name, rec in actuators.items():
        assert rec.link_inertia_nominal_kg_m2 == pytest.approx(survey[name].nominal_kg_m2,
                                                               rel=0.01), name
        assert rec.link_inertia_max_kg_m2 == pytest.approx(survey[name].max_kg_m2,
                                                           rel=0.01), name


def test_nominal_inertia_is_the_home_posture_diagonal(rigid: tuple, actuators: dict) -> None:
    model, data = rigid
    diag = np.diagonal(pin.crba(model, data, np.zeros(10)))
    got = [actuators[j].link_inertia_nominal_kg_m2 for j in ALL_JOINTS]
    assert got == pytest.approx(diag, rel=0.01)


def test_effort_limit_is_the_actuator_peak_torque(actuators: dict) -> None:
    limits = load_joint_limits()
    for name, rec in actuators.items():
        peak = rec.gear_ratio * rec.torque_constant_nm_a * rec.current_limit_a
        assert limits[name].effort_nm == pytest.approx(peak, rel=1e-9), name
        assert rec.peak_torque_nm == pytest.approx(peak, rel=1e-12)
