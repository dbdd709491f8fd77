"""Where the description files are: the URDF and the actuator YAML.

Resolution order of the description directory (the one holding ``urdf/`` and ``config/``):

1. the environment variable ``LOWER_BODY_DESCRIPTION_DIR`` if it is set;
2. the package's share directory from the ament index (a colcon install);
3. the source tree next to this module (an editable pip install).
"""
from __future__ import annotations

import os
from pathlib import Path

from lower_body_msgs_py.errors import ConfigError

PACKAGE = 'lower_body_description'
ENV_VAR = 'LOWER_BODY_DESCRIPTION_DIR'
URDF_NAME = 'lower_body.urdf'
#: The URDF of each robot (``lower_body_msgs_py.joints.ROBOTS``).
URDF_NAMES = {'paper': URDF_NAME, 'ankle_roll': 'lower_body_ankle_roll.urdf'}
ACTUATORS_NAME = 'actuators.yaml'


def _share_directory() -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        share = Path(get_package_share_directory(PACKAGE))
    except (KeyError, LookupError, OSError, ValueError):
        # PackageNotFoundError is a KeyError; an unset AMENT_PREFIX_PATH is an OSError.
        return None
    return share if (share / 'urdf' / URDF_NAME).is_file() else None


def description_dir() -> Path:
    """The directory holding ``urdf/lower_body.urdf`` and ``config/actuators.yaml``."""
    env = os.environ.get(ENV_VAR)
    if env:
        path = Path(env).expanduser()
        if not path.is_dir():
            raise ConfigError(f'${ENV_VAR}', ENV_VAR, 'an existing directory', env)
        return path
    share = _share_directory()
    if share is not None:
        return share
    return Path(__file__).resolve().parents[1]


def urdf_path(robot: str = 'paper') -> Path:
    """Path of the URDF of ``robot`` (a name of :data:`URDF_NAMES`; default the paper's)."""
    if robot not in URDF_NAMES:
        raise ConfigError('robot', 'robot', f'one of {tuple(URDF_NAMES)}', robot)
    return description_dir() / 'urdf' / URDF_NAMES[robot]


def actuators_path() -> Path:
    """Path of the per-joint actuator records (YAML)."""
    return description_dir() / 'config' / ACTUATORS_NAME


def urdf_text(robot: str = 'paper') -> str:
    """The URDF of ``robot`` as a string (for ``robot_description``)."""
    path = urdf_path(robot)
    try:
        return path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ConfigError(str(path), 'urdf', 'a readable URDF file', str(exc)) from exc
