"""Declaring and validating node parameters, shared by every node.

Each parameter is declared once with a default and a description; :func:`choice`,
:func:`positive` and friends turn a bad value into a :class:`ConfigError` that names the
node, the parameter and the expectation, so a wrong ``--params-file`` fails at start-up.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import PAPER, ROBOTS, Robot, robot_named
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node


def declare(node: Node, name: str, default: Any, description: str) -> Any:
    """Declare ``name`` with ``default`` and return its value (from args or YAML).

    Declared with dynamic typing, so that ``1`` for a float parameter is accepted; the
    validators below check the type themselves and fail with a clear :class:`ConfigError`.
    """
    if not node.has_parameter(name):
        try:
            node.declare_parameter(name, default, ParameterDescriptor(
                description=description, dynamic_typing=True))
        except (ParameterException, InvalidParameterTypeException) as err:
            raise ConfigError(_source(node), name, description, str(err)) from None
    return node.get_parameter(name).value


def _source(node: Node) -> str:
    return f'parameters of node {node.get_fully_qualified_name()}'


def choice(node: Node, name: str, default: str, options: Sequence[str], description: str) -> str:
    """A string parameter that must be one of ``options``."""
    value = declare(node, name, default, f'{description} One of {list(options)}.')
    if value not in options:
        raise ConfigError(_source(node), name, f'one of {list(options)}', value)
    return value


def number(node: Node, name: str, default: float, description: str, *, minimum: float = -math.inf,
           strictly_positive: bool = False) -> float:
    """A finite float parameter with an optional lower bound."""
    value = declare(node, name, float(default), description)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(_source(node), name, 'a finite number', value)
    if strictly_positive and value <= 0:
        raise ConfigError(_source(node), name, 'a number > 0', value)
    if value < minimum:
        raise ConfigError(_source(node), name, f'a number >= {minimum}', value)
    return float(value)


def integer(node: Node, name: str, default: int, description: str, *, minimum: int = 0) -> int:
    """An integer parameter with a lower bound."""
    value = declare(node, name, int(default), description)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(_source(node), name, f'an integer >= {minimum}', value)
    return value


def text(node: Node, name: str, default: str, description: str, *, required: bool = False) -> str:
    """A string parameter; ``required`` rejects the empty string."""
    value = declare(node, name, default, description)
    if not isinstance(value, str) or (required and not value):
        raise ConfigError(_source(node), name, 'a non-empty string' if required else 'a string',
                          value)
    return value


def flag(node: Node, name: str, default: bool, description: str) -> bool:
    """A boolean parameter."""
    value = declare(node, name, default, description)
    if not isinstance(value, bool):
        raise ConfigError(_source(node), name, 'true or false', value)
    return value


def string_list(node: Node, name: str, default: Sequence[str], description: str) -> list[str]:
    """A string-array parameter."""
    value = declare(node, name, list(default), description)
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise ConfigError(_source(node), name, 'a list of strings', value)
    return list(value)


def number_list(node: Node, name: str, default: Sequence[float], description: str) -> list[float]:
    """A double-array parameter of finite values."""
    value = declare(node, name, [float(v) for v in default] or [0.0], description)
    if not isinstance(value, (list, tuple)) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in value):
        raise ConfigError(_source(node), name, 'a list of finite numbers', value)
    return [float(v) for v in value]


def robot(node: Node) -> Robot:
    """The ``robot`` parameter every node of a stack declares: the robot description
    (``lower_body_msgs_py.joints.ROBOTS``; default the paper's)."""
    name = choice(node, 'robot', PAPER.name, tuple(ROBOTS),
                  'The robot description: paper (five joints a leg, the default) or '
                  'ankle_roll (an ankle roll joint after each ankle pitch, twelve joints).')
    return robot_named(name)
