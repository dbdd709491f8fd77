"""Pushes on the pelvis (``lower_body_sim.push``, ``GroundLowerBody.pushes``): the schedule in
sim time, and the push's physics in the air, where nothing but it changes the momentum."""
from __future__ import annotations

import math

import numpy as np
import pytest
from lower_body_description.actuators import load_actuators
from lower_body_description.paths import urdf_path
from lower_body_description.robot_model import import_pinocchio
from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_sim.physics import make_physics
from lower_body_sim.push import Push, PushSchedule, push_schedule

BENT = {'right_hip_pitch': -0.3, 'right_knee_pitch': 0.6, 'right_ankle_pitch': -0.3,
        'left_hip_pitch': -0.3, 'left_knee_pitch': 0.6, 'left_ankle_pitch': -0.3}


@pytest.fixture(scope='module')
def actuators():
    return load_actuators()


def test_a_push_covers_its_window_of_whole_steps_in_its_heading():
    schedule = PushSchedule([Push(1.0, 0.1, 50.0, 90.0), Push(1.05, 0.1, 20.0, 0.0)])
    on = [k for k in range(2000) if schedule.force_at(k * 1e-3).any()]
    assert on[0] == 1000 and on[-1] == 1149 and len(on) == 150
    assert schedule.force_at(1.02) == pytest.approx([0.0, 50.0, 0.0], abs=1e-12)
    assert schedule.force_at(1.07) == pytest.approx([20.0, 50.0, 0.0], abs=1e-12)
    assert schedule.force_at(1.12) == pytest.approx([20.0, 0.0, 0.0], abs=1e-12)
    assert Push(0.0, 0.1, 137.5).impulse_n_s == pytest.approx(13.75)


def test_the_parameter_lists_make_a_schedule_and_bad_ones_are_refused():
    assert not push_schedule([0.0], [0.0], [0.0], [0.0])  # the default: no push
    s = push_schedule([1.0, 2.0], [0.1, 0.2], [10.0, 0.0], [0.0, 90.0])
    assert s.pushes == (Push(1.0, 0.1, 10.0, 0.0),)
    for bad, key in ((([1.0], [0.1, 0.2], [5.0], [0.0]), 'push_duration_s'),
                     (([1.0], [0.0], [5.0], [0.0]), 'push_duration_s'),
                     (([-1.0], [0.1], [5.0], [0.0]), 'push_start_s'),
                     (([1.0], [0.1], [-5.0], [0.0]), 'push_force_n')):
        with pytest.raises(ConfigError, match=key):
            push_schedule(*bad)


@pytest.mark.parametrize('base', ['floating', 'planarized'])
def test_in_the_air_the_push_is_the_momentum_change(actuators, base):
    """2 m above the ground, every joint held: the centre of mass's velocity changes by
    J/m horizontally (the planarizer's y excepted, which it holds) and the push acts over
    exactly its steps, recorded as applied."""
    pin = import_pinocchio()
    with make_physics(urdf_path(), actuators, base=base, initial_positions=BENT) as physics:
        physics.hold_passive(ALL_JOINTS)
        physics._place_base(2.0)
        push = Push(0.010, 0.05, 200.0, 30.0)
        physics.pushes = PushSchedule([push])
        model, data = physics._model, physics._data
        mass = physics.total_mass_kg()

        def com_velocity():
            q, v = physics._pinocchio_state()
            pin.centerOfMass(model, data, q, v)
            return data.vcom[0].copy()

        zeros = np.zeros(len(ALL_JOINTS))
        applied = []
        for _ in range(10):
            physics.step(zeros)
        v0 = com_velocity()
        for _ in range(60):
            physics.step(zeros)
            applied.append(physics.push_force_n.copy())
        dv = com_velocity() - v0
        applied = np.array(applied)
        assert int(applied.any(axis=1).sum()) == 50
        impulse = applied.sum(axis=0) * physics.dt_s
        assert impulse == pytest.approx(push.force_world_n * 0.05, abs=1e-12)
        expected = impulse / mass
        # to 1e-4: the joints' position motors are constraints Bullet solves iteratively
        assert dv[0] == pytest.approx(expected[0], rel=1e-4)
        if base == 'floating':
            assert dv[1] == pytest.approx(expected[1], rel=1e-4)
        else:
            assert abs(dv[1]) < 1e-12
        assert dv[2] == pytest.approx(-9.81 * 0.06, rel=1e-3)  # free fall meanwhile


@pytest.mark.parametrize('base', ['floating', 'planarized'])
def test_the_rotor_shaping_counts_the_push(actuators, base):
    """In the air, one pushed step with the shaped torques gives the accelerations of
    Pinocchio's ABA with the rotor armature and the push as an external force (Eq. 14)."""
    pin = import_pinocchio()
    with make_physics(urdf_path(), actuators, base=base, initial_positions=BENT) as physics:
        physics._place_base(2.0)
        physics.pushes = PushSchedule([Push(0.0, 0.01, 300.0, 45.0)])
        q, v = physics._pinocchio_state()
        rng = np.random.default_rng(2)
        tau = rng.uniform(-5.0, 5.0, len(ALL_JOINTS))
        model = physics._model
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        frame = model.frames[model.getFrameId('pelvis')]
        joint = data.oMi[frame.parentJoint]
        com = np.array(physics._pelvis_com_world())
        force = Push(0.0, 0.01, 300.0, 45.0).force_world_n
        physics.step(tau)
        _, v1 = physics._pinocchio_state()
        nb = physics._nb
        local = pin.Force(joint.rotation.T @ force,
                          joint.rotation.T @ np.cross(com - joint.translation, force))
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        fext[frame.parentJoint] = local
        model.armature = np.concatenate([np.zeros(nb), physics.reflected_inertia_kg_m2])
        try:
            applied = np.concatenate([np.zeros(nb), tau])
            expected = pin.aba(model, data, q, v, applied, fext)
            unpushed = pin.aba(model, data, q, v, applied)
        finally:
            model.armature = np.zeros(model.nv)
        measured = (v1 - v) / physics.dt_s
        scale = np.abs(expected).max()
        assert np.abs(measured[nb:] - expected[nb:]).max() < 1e-6 * scale
        assert np.abs(expected[nb:] - unpushed[nb:]).max() > 1e-3 * scale  # it mattered
        assert not math.isnan(physics.time_s) and physics.time_s == pytest.approx(1e-3)
