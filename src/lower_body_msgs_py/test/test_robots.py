"""The robots' joint sets: the paper's ten unchanged, the ankle-roll robot's twelve."""
import pytest
from lower_body_msgs_py import topics
from lower_body_msgs_py.errors import UnknownJointError
from lower_body_msgs_py.joints import (
    ALL_JOINTS,
    ANKLE_ROLL,
    LEG_JOINTS,
    PAPER,
    ROBOTS,
    check_joint,
    joints_for,
    leg_joints,
    paper_number,
    robot_named,
)


def test_the_paper_robot_is_the_module_table():
    assert PAPER.all_joints == ALL_JOINTS and len(ALL_JOINTS) == 10
    assert PAPER.leg == LEG_JOINTS
    for legs in ('right', 'left', 'both'):
        assert PAPER.joints_for(legs) == joints_for(legs)
    assert PAPER.leg_joints('left') == leg_joints('left')
    assert next(iter(ROBOTS)) == 'paper'  # the default


def test_the_ankle_roll_robot_adds_joint_six_after_each_ankle_pitch():
    joints = ANKLE_ROLL.all_joints
    assert len(joints) == 12
    assert ANKLE_ROLL.leg_joints('right') == (*leg_joints('right'), 'right_ankle_roll')
    assert joints[6:] == (*leg_joints('left'), 'left_ankle_roll')
    # the paper's joints keep their names and numbers; the roll is 6
    assert [paper_number(j) for j in leg_joints('right')] == [2, 3, 1, 4, 5]
    assert paper_number('left_ankle_roll') == 6
    assert ANKLE_ROLL.index('left_ankle_roll') == 11
    assert robot_named('ankle_roll') is ANKLE_ROLL


def test_each_robot_refuses_the_others_joints():
    with pytest.raises(UnknownJointError):
        check_joint('right_ankle_roll')
    with pytest.raises(UnknownJointError):
        PAPER.index('right_ankle_roll')
    with pytest.raises(UnknownJointError):
        ANKLE_ROLL.check_joint('right_toe_pitch')
    with pytest.raises(UnknownJointError):
        robot_named('biped')
    # topics take any robot's joint
    assert topics.setpoint('right_ankle_roll') == '/lower_body/right_ankle_roll/setpoint'
    with pytest.raises(UnknownJointError):
        topics.setpoint('right_toe_pitch')
