"""Per-joint actuator records (drive train, motor, encoder, structure), loaded and validated.

The YAML (``config/actuators.yaml``) has one mapping per joint under ``actuators:``; every
key of :class:`ActuatorParams` (but ``joint``, which is the mapping key) and of
:class:`StructuralData` (nested under ``structure:``) is required. A bad file raises
:class:`~lower_body_msgs_py.errors.ConfigError` naming the file, the key and what was
expected.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml
from lower_body_description.paths import actuators_path
from lower_body_msgs_py.errors import ConfigError, UnknownJointError
from lower_body_msgs_py.joints import ALL_JOINTS, KNOWN_JOINTS, check_known_joint


@dataclass(frozen=True, slots=True)
class StructuralData:
    """The link's structure for the resonance bound (paper Eq. 36-38).

    The link is modelled as a cantilever of length L with a tip mass M:
    ω_o = sqrt(3 E I / (L³ M)) (Eq. 38) is its structural frequency when the actuator sees
    the effective inertia I_o; the lowest resonance is at the largest effective inertia
    I_max: ω_res = ω_o sqrt(I_o / I_max) (Eq. 36).
    """

    youngs_modulus_pa: float      # E
    area_moment_m4: float         # I (second moment of area of the link section)
    length_m: float               # L
    mass_kg: float                # M (mass carried at the tip)

    @property
    def natural_frequency_rad_s(self) -> float:
        """ω_o = sqrt(3 E I / (L³ M)) of Eq. 38 (rad/s)."""
        return math.sqrt(3.0 * self.youngs_modulus_pa * self.area_moment_m4
                         / (self.length_m ** 3 * self.mass_kg))


@dataclass(frozen=True, slots=True)
class ActuatorParams:
    """One joint's drive train: DC motor + reduction gear + link (paper Eq. 8-24)."""

    joint: str
    gear_ratio: float                    # η (link turns once per η motor turns), η ≫ 1
    rotor_inertia_kg_m2: float           # I_a, motor side
    rotor_damping_nm_s_rad: float        # B_a, motor-bearing viscous friction, motor side
    link_damping_nm_s_rad: float         # B, link-bearing viscous friction, link side
    torque_constant_nm_a: float          # K_T
    back_emf_v_s_rad: float              # K_b
    armature_resistance_ohm: float       # R_a
    voltage_limit_v: float               # supply voltage, |e_a| ≤ this
    current_limit_a: float               # driver current limit, |i_a| ≤ this
    encoder_counts_per_rev: int          # motor-side encoder resolution
    link_inertia_nominal_kg_m2: float    # M of Eq. 20: M_ii(q) at the home posture
    link_inertia_max_kg_m2: float        # largest M_ii(q) over the joint range (Eq. 36)
    structure: StructuralData

    @property
    def peak_torque_nm(self) -> float:
        """Largest link-side torque the actuator can give: η K_T i_max."""
        return self.gear_ratio * self.torque_constant_nm_a * self.current_limit_a

    @property
    def reflected_inertia_kg_m2(self) -> float:
        """Rotor inertia seen at the link, η² I_a (Eq. 14)."""
        return self.gear_ratio ** 2 * self.rotor_inertia_kg_m2

    @property
    def reflected_damping_nm_s_rad(self) -> float:
        """Link-side damping of the drive train, B + η² B_a (Eq. 14)."""
        return self.link_damping_nm_s_rad + self.gear_ratio ** 2 * self.rotor_damping_nm_s_rad


# --- loading and validation ----------------------------------------------------------------

#: What each numeric field must be: (python type, lower bound, bound is strict, wording).
_POSITIVE = (float, 0.0, True, 'a positive number')
_NON_NEGATIVE = (float, 0.0, False, 'a non-negative number')
_RULES: dict[str, tuple[type, float, bool, str]] = {
    'gear_ratio': (float, 1.0, True, 'a number greater than 1'),
    'rotor_inertia_kg_m2': _POSITIVE,
    'rotor_damping_nm_s_rad': _NON_NEGATIVE,
    'link_damping_nm_s_rad': _NON_NEGATIVE,
    'torque_constant_nm_a': _POSITIVE,
    'back_emf_v_s_rad': _POSITIVE,
    'armature_resistance_ohm': _POSITIVE,
    'voltage_limit_v': _POSITIVE,
    'current_limit_a': _POSITIVE,
    'encoder_counts_per_rev': (int, 0.0, True, 'a positive integer'),
    'link_inertia_nominal_kg_m2': _POSITIVE,
    'link_inertia_max_kg_m2': _POSITIVE,
    'youngs_modulus_pa': _POSITIVE,
    'area_moment_m4': _POSITIVE,
    'length_m': _POSITIVE,
    'mass_kg': _POSITIVE,
}

_ACTUATOR_KEYS = tuple(f.name for f in fields(ActuatorParams) if f.name != 'joint')
_STRUCTURE_KEYS = tuple(f.name for f in fields(StructuralData))


def _number(value: Any, rule: tuple[type, float, bool, str], source: str, key: str) -> Any:
    kind, bound, strict, expected = rule
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(source, key, expected, value)
    if kind is int and not isinstance(value, int):
        raise ConfigError(source, key, expected, value)
    if not math.isfinite(value):
        raise ConfigError(source, key, expected, value)
    if value < bound or (strict and value == bound):
        raise ConfigError(source, key, expected, value)
    return kind(value)


def _check_keys(entry: Any, required: tuple[str, ...], source: str, key: str,
                optional: tuple[str, ...] = ()) -> Mapping[str, Any]:
    if not isinstance(entry, Mapping):
        raise ConfigError(source, key, 'a mapping', entry)
    for name in required:
        if name not in entry:
            raise ConfigError(source, f'{key}.{name}', 'this key to be present')
    for name in entry:
        if name not in required and name not in optional:
            raise ConfigError(source, f'{key}.{name}',
                              f'no such key (allowed: {", ".join(required)})')
    return entry


def _structure(entry: Any, source: str, key: str) -> StructuralData:
    _check_keys(entry, _STRUCTURE_KEYS, source, key)
    return StructuralData(**{n: _number(entry[n], _RULES[n], source, f'{key}.{n}')
                             for n in _STRUCTURE_KEYS})


def _actuator(joint: str, entry: Any, source: str) -> ActuatorParams:
    key = f'actuators.{joint}'
    _check_keys(entry, _ACTUATOR_KEYS, source, key, optional=('joint',))
    if 'joint' in entry and entry['joint'] != joint:
        raise ConfigError(source, f'{key}.joint', f'{joint!r} (the mapping key)', entry['joint'])
    values: dict[str, Any] = {n: _number(entry[n], _RULES[n], source, f'{key}.{n}')
                              for n in _ACTUATOR_KEYS if n != 'structure'}
    if values['link_inertia_max_kg_m2'] < values['link_inertia_nominal_kg_m2']:
        raise ConfigError(source, f'{key}.link_inertia_max_kg_m2',
                          f'at least link_inertia_nominal_kg_m2 '
                          f'({values["link_inertia_nominal_kg_m2"]})',
                          values['link_inertia_max_kg_m2'])
    values['structure'] = _structure(entry['structure'], source, f'{key}.structure')
    return ActuatorParams(joint=joint, **values)


def _read_yaml(path: Path) -> Any:
    source = str(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ConfigError(source, 'actuators', 'a readable YAML file', str(exc)) from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(source, 'actuators', 'well-formed YAML',
                          str(exc).replace('\n', ' ')) from exc


def load_actuators(path: str | Path | None = None,
                   joints: Iterable[str] | None = None) -> dict[str, ActuatorParams]:
    """Load and validate the actuator records (default :func:`~.paths.actuators_path`).

    Every joint of ``joints`` (default: all of :data:`ALL_JOINTS`) must have a record; only
    those are returned, in the order of ``joints``. Records of other known joints are
    validated too; an unknown joint name, a missing or extra key, a wrong type (a bool is not
    a number, an encoder count must be an integer), a non-finite or out-of-range value each
    raise :class:`ConfigError` naming the file, the dotted key and what was expected.
    """
    file = Path(path) if path is not None else actuators_path()
    source = str(file)
    data = _read_yaml(file)
    if not isinstance(data, Mapping):
        raise ConfigError(source, '<top level>', "a mapping with the key 'actuators'", data)
    if 'actuators' not in data:
        raise ConfigError(source, 'actuators', 'this top-level key to be present')
    entries = data['actuators']
    if not isinstance(entries, Mapping):
        raise ConfigError(source, 'actuators', 'a mapping of joint name to record', entries)
    wanted = tuple(joints) if joints is not None else ALL_JOINTS
    for name in (*wanted, *entries):
        try:
            check_known_joint(name)
        except UnknownJointError:
            raise ConfigError(source, f'actuators.{name}',
                              f'a joint name, one of {", ".join(KNOWN_JOINTS)}') from None
    records = {name: _actuator(name, entry, source) for name, entry in entries.items()}
    for name in wanted:
        if name not in records:
            raise ConfigError(source, f'actuators.{name}', 'a record for this joint')
    return {name: records[name] for name in wanted}
