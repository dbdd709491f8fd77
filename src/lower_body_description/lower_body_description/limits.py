"""Joint limits (position, velocity, effort) read from the URDF with the standard library only.

The slave process uses this module, so it imports neither Pinocchio nor pybullet.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from lower_body_description.paths import urdf_path
from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import PAPER, Robot


@dataclass(frozen=True, slots=True)
class JointLimits:
    """Limits of one revolute joint, link side."""

    lower_rad: float
    upper_rad: float
    velocity_rad_s: float
    effort_nm: float

    def clamp_position(self, position_rad: float) -> float:
        """``position_rad`` clamped into [lower_rad, upper_rad]."""
        return min(max(position_rad, self.lower_rad), self.upper_rad)


def _float_attr(elem: ET.Element, attr: str, source: str, key: str) -> float:
    raw = elem.get(attr)
    try:
        value = float(raw)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigError(source, f'{key}.{attr}', 'a number', raw) from None
    if not math.isfinite(value):
        raise ConfigError(source, f'{key}.{attr}', 'a finite number', raw)
    return value


def _joint_limits(joint: ET.Element, source: str) -> JointLimits:
    key = f'joint[{joint.get("name")}].limit'
    limit = joint.find('limit')
    if limit is None:
        raise ConfigError(source, key, 'a <limit> element')
    lower, upper, velocity, effort = (_float_attr(limit, a, source, key)
                                      for a in ('lower', 'upper', 'velocity', 'effort'))
    if not lower < upper:
        raise ConfigError(source, f'{key}.upper', f'greater than lower ({lower})', upper)
    if velocity <= 0.0:
        raise ConfigError(source, f'{key}.velocity', 'a positive number', velocity)
    if effort <= 0.0:
        raise ConfigError(source, f'{key}.effort', 'a positive number', effort)
    return JointLimits(lower, upper, velocity, effort)


def load_joint_limits(urdf: str | Path | None = None,
                      robot: Robot = PAPER) -> dict[str, JointLimits]:
    """Limits of every joint of ``robot`` (default the paper's) from the URDF (default the
    robot's, :func:`urdf_path`).

    Returns them in ``robot.all_joints`` order. Raises :class:`ConfigError` if the file is
    unreadable or malformed, or lacks a revolute joint of the table.
    """
    path = Path(urdf) if urdf is not None else urdf_path(robot.name)
    source = str(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(source, 'robot', 'a readable, well-formed URDF file', str(exc)) from exc
    if root.tag != 'robot':
        raise ConfigError(source, 'robot', 'a <robot> root element', root.tag)
    found = {j.get('name'): j for j in root.iter('joint')}
    limits: dict[str, JointLimits] = {}
    for name in robot.all_joints:
        joint = found.get(name)
        if joint is None:
            raise ConfigError(source, f'joint[{name}]', 'a joint of that name')
        if joint.get('type') != 'revolute':
            raise ConfigError(source, f'joint[{name}].type', "'revolute'", joint.get('type'))
        limits[name] = _joint_limits(joint, source)
    return limits
