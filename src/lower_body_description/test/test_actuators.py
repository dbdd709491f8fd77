"""The actuator records: the real file loads, and every kind of bad file fails clearly."""
from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any, Callable

import pytest
import yaml
from lower_body_description.actuators import load_actuators
from lower_body_description.paths import actuators_path
from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import ALL_JOINTS

KNEE = 'right_knee_pitch'


@pytest.fixture(scope='module')
def good() -> dict[str, Any]:
    return yaml.safe_load(actuators_path().read_text(encoding='utf-8'))


def test_real_file_loads_all_joints_with_physical_values() -> None:
    records = load_actuators()
    assert tuple(records) == ALL_JOINTS
    for name, rec in records.items():
        assert rec.joint == name
        assert 100 <= rec.gear_ratio <= 160                         # highly geared
        assert rec.back_emf_v_s_rad == pytest.approx(rec.torque_constant_nm_a, rel=0.01)
        assert 60.0 <= rec.peak_torque_nm <= 120.0
        assert 100.0 <= rec.structure.natural_frequency_rad_s <= 400.0
        assert rec.link_inertia_max_kg_m2 >= rec.link_inertia_nominal_kg_m2
        assert isinstance(rec.encoder_counts_per_rev, int)


def test_joints_argument_restricts_and_requires(tmp_path: Path, good: dict) -> None:
    only = load_actuators(joints=[KNEE, 'left_hip_yaw'])
    assert tuple(only) == (KNEE, 'left_hip_yaw')
    data = copy.deepcopy(good)
    del data['actuators']['left_hip_yaw']
    path = tmp_path / 'partial.yaml'
    path.write_text(yaml.safe_dump(data))
    assert tuple(load_actuators(path, joints=[KNEE])) == (KNEE,)
    with pytest.raises(ConfigError) as err:
        load_actuators(path)
    assert 'actuators.left_hip_yaw' in str(err.value)


def _set(key: str, value: Any) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        *parents, last = key.split('.')
        node = data
        for p in parents:
            node = node[p]
        node[last] = value
    return edit


def _delete(key: str) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        *parents, last = key.split('.')
        node = data
        for p in parents:
            node = node[p]
        del node[last]
    return edit


def _rename_joint(data: dict) -> None:
    data['actuators']['right_knee_yaw'] = data['actuators'].pop(KNEE)


K = f'actuators.{KNEE}'
BAD_EDITS = {
    'missing key': (_delete(f'{K}.torque_constant_nm_a'), f'{K}.torque_constant_nm_a',
                    'present'),
    'missing structure key': (_delete(f'{K}.structure.length_m'), f'{K}.structure.length_m',
                              'present'),
    'wrong type': (_set(f'{K}.armature_resistance_ohm', 'three'), f'{K}.armature_resistance_ohm',
                   'a positive number'),
    'bool is not a number': (_set(f'{K}.gear_ratio', True), f'{K}.gear_ratio',
                             'a number greater than 1'),
    'encoder count must be int': (_set(f'{K}.encoder_counts_per_rev', 4096.0),
                                  f'{K}.encoder_counts_per_rev', 'a positive integer'),
    'negative inertia': (_set(f'{K}.rotor_inertia_kg_m2', -1e-5), f'{K}.rotor_inertia_kg_m2',
                         'a positive number'),
    'zero resistance': (_set(f'{K}.armature_resistance_ohm', 0), f'{K}.armature_resistance_ohm',
                        'a positive number'),
    'NaN': (_set(f'{K}.current_limit_a', math.nan), f'{K}.current_limit_a',
            'a positive number'),
    'infinite': (_set(f'{K}.structure.youngs_modulus_pa', math.inf),
                 f'{K}.structure.youngs_modulus_pa', 'a positive number'),
    'negative damping': (_set(f'{K}.rotor_damping_nm_s_rad', -0.1), f'{K}.rotor_damping_nm_s_rad',
                         'a non-negative number'),
    'gear not above 1': (_set(f'{K}.gear_ratio', 1), f'{K}.gear_ratio', 'greater than 1'),
    'unknown joint': (_rename_joint, 'actuators.right_knee_yaw', 'a joint name'),
    'extra key': (_set(f'{K}.colour', 'red'), f'{K}.colour', 'no such key'),
    'structure not a mapping': (_set(f'{K}.structure', 3), f'{K}.structure', 'a mapping'),
    'max below nominal': (_set(f'{K}.link_inertia_max_kg_m2', 1e-6),
                          f'{K}.link_inertia_max_kg_m2', 'at least link_inertia_nominal'),
    'no actuators key': (lambda d: d.pop('actuators'), 'actuators', 'top-level key'),
}


@pytest.mark.parametrize('case', sorted(BAD_EDITS))
def test_bad_value_names_file_key_and_expectation(case: str, tmp_path: Path,
                                                  good: dict) -> None:
    edit, key, expected = BAD_EDITS[case]
    data = copy.deepcopy(good)
    edit(data)
    path = tmp_path / 'actuators.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_actuators(path)
    message = str(err.value)
    assert str(path) in message
    assert repr(key) in message
    assert expected in message
    assert err.value.key == key and err.value.source == str(path)


@pytest.mark.parametrize('text, key, expected', [
    ('actuators: {right_knee_pitch: [1, 2\n', 'actuators', 'well-formed YAML'),
    ('- just\n- a list\n', '<top level>', 'a mapping'),
    ('actuators: 12\n', 'actuators', 'a mapping of joint name'),
])
def test_bad_document_names_file_key_and_expectation(text: str, key: str, expected: str,
                                                     tmp_path: Path) -> None:
    path = tmp_path / 'broken.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_actuators(path)
    message = str(err.value)
    assert str(path) in message and repr(key) in message and expected in message


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='readable YAML'):
        load_actuators(tmp_path / 'nope.yaml')
