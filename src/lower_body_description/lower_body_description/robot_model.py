"""The Pinocchio model of the lower body (rigid bodies, optionally with rotor armature).

Pinocchio's ``model.armature`` adds a diagonal inertia to the joint-space mass matrix; in
Pinocchio 4.1 ``crba``, ``rnea`` and ``aba`` all include it (checked by
``test/test_description_fidelity.py``). For a geared joint it is the reflected rotor inertia
η² I_a of Eq. 14.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from lower_body_description.paths import urdf_path
from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import PAPER, Robot


def import_pinocchio() -> Any:
    """The pinocchio module, or a ConfigError saying how to install it."""
    try:
        import pinocchio
    except ImportError as exc:
        raise ConfigError('python environment', 'pinocchio',
                          'the pinocchio package (pip install pin)', str(exc)) from exc
    return pinocchio


def build_pinocchio_model(urdf: str | Path | None = None,
                          armature: Mapping[str, float] | None = None,
                          robot: Robot = PAPER) -> tuple[Any, Any]:
    """``(model, data)`` of the fixed-base ``robot`` (default the paper's; ``urdf`` defaults to
    its URDF), joints in ``robot.all_joints`` order.

    ``armature`` maps joint names to the reflected rotor inertia η² I_a (kg·m²) to put in
    ``model.armature``; joints not named keep 0. Raises :class:`ConfigError` if Pinocchio
    is missing, the URDF does not load, or its joints are not the robot's.
    """
    pin = import_pinocchio()
    path = Path(urdf) if urdf is not None else urdf_path(robot.name)
    joints = robot.all_joints
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError, OSError) as exc:
        raise ConfigError(str(path), 'robot', 'a URDF that Pinocchio can load', str(exc)) from exc
    names = tuple(model.names[1:])
    if names != joints or model.nq != len(joints) or model.nv != len(joints):
        raise ConfigError(str(path), 'joints', f'the revolute joints {joints} in this order',
                          names)
    if armature:
        values = np.zeros(model.nv)
        for name, value in armature.items():
            values[robot.index(name)] = float(value)
        if not np.all(np.isfinite(values)) or np.any(values < 0.0):
            raise ConfigError('armature', 'armature', 'finite non-negative inertias (kg m^2)',
                              dict(armature))
        model.armature = values
    return model, model.createData()


def joint_space_inertia(model: Any, data: Any, q: np.ndarray) -> np.ndarray:
    """Full symmetric M(q) (kg·m², including ``model.armature``) at joint positions ``q``."""
    pin = import_pinocchio()
    upper = pin.crba(model, data, np.asarray(q, dtype=float))
    return np.triu(upper) + np.triu(upper, 1).T
