"""The second description: the paper's URDF with an ankle roll per leg, generated, and its
actuator records."""
import math

import numpy as np
import pytest
from lower_body_description.actuators import load_actuators
from lower_body_description.ankle_roll import ankle_roll_urdf_text
from lower_body_description.inertia_survey import survey_inertia
from lower_body_description.limits import load_joint_limits
from lower_body_description.paths import urdf_path
from lower_body_description.robot_model import build_pinocchio_model, import_pinocchio
from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import ALL_JOINTS, ANKLE_ROLL


def test_the_file_is_what_the_generator_gives():
    assert urdf_path('ankle_roll').read_text(encoding='utf-8') == ankle_roll_urdf_text()
    with pytest.raises(ConfigError):
        urdf_path('biped')


def test_the_model_is_the_paper_legs_with_a_roll_at_the_ankle():
    pin = import_pinocchio()
    paper, paper_data = build_pinocchio_model()
    model, data = build_pinocchio_model(robot=ANKLE_ROLL)
    assert tuple(model.names[1:]) == ANKLE_ROLL.all_joints
    assert sum(i.mass for i in model.inertias) == pytest.approx(
        sum(i.mass for i in paper.inertias) + 1.2)  # the two 0.6-kg roll housings
    rng = np.random.default_rng(3)
    for _ in range(5):
        q10 = rng.uniform(-0.3, 0.3, 10)
        q12 = np.insert(q10, [5, 10], 0.0)  # the rolls at 0
        pin.framesForwardKinematics(paper, paper_data, q10)
        pin.framesForwardKinematics(model, data, q12)
        for foot in ('right_foot', 'left_foot'):
            a = paper_data.oMf[paper.getFrameId(foot)]
            b = data.oMf[model.getFrameId(foot)]
            assert np.allclose(a.homogeneous, b.homogeneous, atol=1e-12)
    # the roll turns the foot about its own x axis, through the ankle pitch axis
    q = np.zeros(12)
    q[ANKLE_ROLL.index('right_ankle_roll')] = 0.2
    pin.framesForwardKinematics(model, data, q)
    foot = data.oMf[model.getFrameId('right_foot')]
    assert np.allclose(foot.rotation, pin.utils.rotate('x', 0.2), atol=1e-12)


def test_the_roll_records_are_stated_like_the_others():
    records = load_actuators(joints=ANKLE_ROLL.all_joints)
    assert len(load_actuators()) == 10 and tuple(load_actuators()) == ALL_JOINTS
    limits = load_joint_limits(robot=ANKLE_ROLL)
    survey = survey_inertia(robot=ANKLE_ROLL, samples=200)
    for side in ('right', 'left'):
        roll, pitch = records[f'{side}_ankle_roll'], records[f'{side}_ankle_pitch']
        assert roll.peak_torque_nm == pytest.approx(pitch.peak_torque_nm)
        assert limits[f'{side}_ankle_roll'].effort_nm == pytest.approx(roll.peak_torque_nm,
                                                                       abs=1e-3)
        s = survey[f'{side}_ankle_roll']
        assert roll.link_inertia_nominal_kg_m2 == pytest.approx(s.nominal_kg_m2, rel=1e-3)
        assert roll.link_inertia_max_kg_m2 == pytest.approx(s.max_kg_m2, rel=1e-3)
        # the structure's cantilever (shank tube, foot + housing at its tip): ω_o = 216 rad/s
        st = roll.structure
        omega = math.sqrt(3 * st.youngs_modulus_pa * st.area_moment_m4
                          / (st.length_m ** 3 * st.mass_kg))
        assert omega == pytest.approx(216.3, abs=0.1)
