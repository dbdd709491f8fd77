"""The joint table: names, kinematic order, legs, the paper's numbering, and the robots.

The paper numbers a leg's joints 1-5 (1 hip pitch, 2 hip yaw, 3 hip roll, 4 knee, 5 ankle
pitch). The URDF chain follows the usual kinematic order yaw -> roll -> pitch -> knee ->
ankle; :data:`LEG_JOINTS` is that order. Every joint name is ``<leg>_<joint>``.

A :class:`Robot` is one description's joint set: ``paper`` (:data:`PAPER`, the default: five
joints a leg, the module-level names below) or ``ankle_roll`` (:data:`ANKLE_ROLL`: the same
five and an ankle roll, joint 6, between the ankle pitch and the foot). Code that serves both
takes a :class:`Robot`; the module-level functions are the paper robot's.
"""
from __future__ import annotations

from dataclasses import dataclass

from lower_body_msgs_py.errors import UnknownJointError

LEGS: tuple[str, ...] = ('right', 'left')

#: Joints of one leg in kinematic order (pelvis to foot).
LEG_JOINTS: tuple[str, ...] = ('hip_yaw', 'hip_roll', 'hip_pitch', 'knee_pitch', 'ankle_pitch')

#: The paper's joint numbers (Section 5, Figures 12-17).
PAPER_NUMBER: dict[str, int] = {
    'hip_pitch': 1, 'hip_yaw': 2, 'hip_roll': 3, 'knee_pitch': 4, 'ankle_pitch': 5,
}

#: Every joint a robot of ours may have, numbered: the paper's 1-5, then the ankle roll.
JOINT_NUMBER: dict[str, int] = {**PAPER_NUMBER, 'ankle_roll': 6}


@dataclass(frozen=True)
class Robot:
    """One description's joints: ``leg`` holds one leg's joint kinds in kinematic order."""

    name: str
    leg: tuple[str, ...]

    @property
    def all_joints(self) -> tuple[str, ...]:
        """Every joint name: the right leg, then the left, each in kinematic order."""
        return tuple(f'{side}_{j}' for side in LEGS for j in self.leg)

    def leg_joints(self, leg: str) -> tuple[str, ...]:
        """The joint names of ``leg`` ('right' or 'left') in kinematic order."""
        if leg not in LEGS:
            raise UnknownJointError(f'unknown leg {leg!r}; expected one of {LEGS}')
        return tuple(f'{leg}_{j}' for j in self.leg)

    def joints_for(self, legs: str) -> tuple[str, ...]:
        """Joint names for a ``--legs`` choice: 'right', 'left' or 'both'."""
        return self.all_joints if legs == 'both' else self.leg_joints(legs)

    def check_joint(self, name: str) -> str:
        """``name`` if it is one of this robot's joints, else :class:`UnknownJointError`."""
        if name not in self.all_joints:
            raise UnknownJointError(f'unknown joint {name!r}; expected one of {self.all_joints}')
        return name

    def index(self, name: str) -> int:
        """The position of joint ``name`` in :attr:`all_joints`."""
        return self.all_joints.index(self.check_joint(name))


#: The paper's robot: five joints a leg, ten in all.
PAPER = Robot('paper', LEG_JOINTS)
#: The paper's legs with an ankle roll joint after the ankle pitch: six a leg, twelve in all.
ANKLE_ROLL = Robot('ankle_roll', (*LEG_JOINTS, 'ankle_roll'))
#: The robots by name (the nodes' ``robot`` parameter); the first is the default.
ROBOTS: dict[str, Robot] = {r.name: r for r in (PAPER, ANKLE_ROLL)}

#: All ten joints of the paper's robot: the right leg, then the left (the URDF order).
ALL_JOINTS: tuple[str, ...] = PAPER.all_joints
#: Every joint name of every robot (topic names accept these).
KNOWN_JOINTS: tuple[str, ...] = ANKLE_ROLL.all_joints


def robot_named(name: str) -> Robot:
    """The :class:`Robot` called ``name`` (one of :data:`ROBOTS`)."""
    if name not in ROBOTS:
        raise UnknownJointError(f'unknown robot {name!r}; expected one of {tuple(ROBOTS)}')
    return ROBOTS[name]


def leg_joints(leg: str) -> tuple[str, ...]:
    """The five joint names of ``leg`` ('right' or 'left') in kinematic order."""
    return PAPER.leg_joints(leg)


def joints_for(legs: str) -> tuple[str, ...]:
    """Joint names for a ``--legs`` choice: 'right', 'left' or 'both'."""
    return PAPER.joints_for(legs)


def check_joint(name: str) -> str:
    """Return ``name`` if it is a joint of the paper's robot, else raise
    :class:`UnknownJointError`."""
    return PAPER.check_joint(name)


def check_known_joint(name: str) -> str:
    """Return ``name`` if it is a joint of any robot (:data:`KNOWN_JOINTS`)."""
    if name not in KNOWN_JOINTS:
        raise UnknownJointError(f'unknown joint {name!r}; expected one of {KNOWN_JOINTS}')
    return name


def split_joint(name: str) -> tuple[str, str]:
    """``'right_knee_pitch'`` -> ``('right', 'knee_pitch')`` (any robot's joint)."""
    check_known_joint(name)
    leg, _, joint = name.partition('_')
    return leg, joint


def paper_number(name: str) -> int:
    """The paper's number (1-5) of a joint name with or without its leg prefix; the ankle
    roll, which the paper does not have, is 6."""
    short = split_joint(name)[1] if name in KNOWN_JOINTS else name
    if short not in JOINT_NUMBER:
        raise UnknownJointError(f'unknown joint {name!r}')
    return JOINT_NUMBER[short]
