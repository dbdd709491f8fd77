"""Joint limits from the URDF (stdlib only) and the resolution of the description files."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from lower_body_description import paths
from lower_body_description.limits import JointLimits, load_joint_limits
from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import ALL_JOINTS

#: The paper's experiment (SPEC.md table): every joint's range must lie inside its limits.
EXPERIMENT = {'hip_pitch': (-0.7875, 0.7875), 'hip_yaw': (-0.2625, 1.75),
              'hip_roll': (0.0, 0.7875), 'knee_pitch': (0.0, 2.1), 'ankle_pitch': (-0.35, 0.7)}


def test_limits_cover_the_paper_experiment_with_margin() -> None:
    limits = load_joint_limits()
    assert tuple(limits) == ALL_JOINTS
    for name, lim in limits.items():
        lo, hi = EXPERIMENT[name.partition('_')[2]]
        assert lim.lower_rad <= lo - 0.04 and lim.upper_rad >= hi + 0.04, name
        assert lim.velocity_rad_s > 3.0 and lim.effort_nm > 50.0


def test_clamp_position() -> None:
    lim = JointLimits(-1.0, 2.0, 5.0, 50.0)
    assert (lim.clamp_position(-3.0), lim.clamp_position(0.5), lim.clamp_position(9.0)) == (
        -1.0, 0.5, 2.0)


def test_limits_module_stays_light() -> None:
    code = ('import sys, lower_body_description.limits as m; m.load_joint_limits(); '
            'print(any(k in sys.modules for k in ("pinocchio", "pybullet", "numpy")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == 'False'


@pytest.mark.parametrize('text, key', [
    ('<robot><joint', 'robot'),
    ('<robo/>', 'robot'),
    ('<robot name="x"/>', 'joint[right_hip_yaw]'),
])
def test_malformed_urdf(text: str, key: str, tmp_path: Path) -> None:
    path = tmp_path / 'bad.urdf'
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_joint_limits(path)
    assert str(path) in str(err.value) and repr(key) in str(err.value)


def test_bad_limit_value(tmp_path: Path) -> None:
    text = paths.urdf_text().replace('effort="62.88"', 'effort="lots"', 1)
    path = tmp_path / 'bad.urdf'
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"joint\[right_hip_yaw\]\.limit\.effort"):
        load_joint_limits(path)


def test_paths_resolution(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv(paths.ENV_VAR, raising=False)
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    source = Path(paths.__file__).resolve().parents[1]
    assert paths.description_dir() == source
    assert paths.urdf_path().is_file() and paths.actuators_path().is_file()
    assert paths.urdf_text().lstrip().startswith('<?xml')
    monkeypatch.setenv(paths.ENV_VAR, str(tmp_path))
    assert paths.urdf_path() == tmp_path / 'urdf' / 'lower_body.urdf'
    monkeypatch.setenv(paths.ENV_VAR, str(tmp_path / 'missing'))
    with pytest.raises(ConfigError, match=paths.ENV_VAR):
        paths.description_dir()


def test_paths_prefers_ament_share(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    share = tmp_path / 'share' / 'lower_body_description'
    (share / 'urdf').mkdir(parents=True)
    (share / 'urdf' / 'lower_body.urdf').write_text('<robot/>')
    index = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'lower_body_description').write_text('')
    monkeypatch.delenv(paths.ENV_VAR, raising=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert paths.description_dir() == share
