"""The Pinocchio model: joint order, armature, and translated errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lower_body_description.inertia_survey import main as survey_main
from lower_body_description.robot_model import build_pinocchio_model, joint_space_inertia
from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import ALL_JOINTS


def test_model_order_and_armature_adds_to_the_diagonal() -> None:
    model, data = build_pinocchio_model()
    assert tuple(model.names[1:]) == ALL_JOINTS
    m0 = joint_space_inertia(model, data, np.zeros(10))
    assert np.allclose(m0, m0.T) and np.all(np.linalg.eigvalsh(m0) > 0)
    geared, gdata = build_pinocchio_model(armature={'right_knee_pitch': 0.26})
    m1 = joint_space_inertia(geared, gdata, np.zeros(10))
    expected = m0.copy()
    expected[3, 3] += 0.26
    assert m1 == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize('text', ['<robot name="x"><link', '<robot name="x"><link name="a"/>'
                                  '</robot>'])
def test_bad_urdf_is_a_config_error(text: str, tmp_path: Path) -> None:
    path = tmp_path / 'bad.urdf'
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        build_pinocchio_model(path)
    assert str(path) in str(err.value)


def test_negative_armature_is_rejected() -> None:
    with pytest.raises(ConfigError, match='non-negative'):
        build_pinocchio_model(armature={'left_hip_yaw': -1.0})


def test_survey_command_prints_every_joint(capsys: pytest.CaptureFixture[str]) -> None:
    survey_main(['--samples', '10'])
    out = capsys.readouterr().out
    assert all(j in out for j in ALL_JOINTS)
