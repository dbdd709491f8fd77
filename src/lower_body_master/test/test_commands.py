"""What the master's commands do and answer (lower_body_master.commands): the replies of
start, stop, hold, turn and enable, a trajectory and a gait period change."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from lower_body_control.gait import GaitParams, GaitTask
from lower_body_control.planner import Planner, ServoModel
from lower_body_description.limits import load_joint_limits
from lower_body_master.commands import Commands, trigger_handler
from lower_body_master.config import MAX_CATCH_UP_PERIODS
from lower_body_master.supervisor import SlaveSupervisor
from lower_body_master.task_tick import TaskTicker
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import ALL_JOINTS, leg_joints
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

JOINTS = leg_joints('right')
MS = 1_000_000
PERIOD_NS = 5 * MS
KNEE = 'right_knee_pitch'


class Graph:
    """Every slave reachable."""

    def __init__(self):
        self.transitions = []

    def alive(self, joint):
        return True

    def lifecycle_ready(self, joint):
        return True

    def request_transition(self, joint, label):
        self.transitions.append((joint, label))


class Log:
    def info(self, msg):
        pass

    warning = error = info


def master(task: str = 'paper'):
    """Commands over a real planner and ticker; ``started`` records start_task's stamps."""
    limits = load_joint_limits()
    planner = Planner(JOINTS, 'ppd', PERIOD_NS, ServoModel.of_slaves(JOINTS, 'ppd'), None)
    ticker = TaskTicker(planner, PERIOD_NS, 1, [lambda sp: sp] * len(JOINTS), lambda k, m: None,
                        max_catch_up_periods=MAX_CATCH_UP_PERIODS)
    supervisor = SlaveSupervisor({j: f'{j}_slave' for j in JOINTS}, 0.1, 0.0, 0.5,
                                 awaiting=True, now_s=0.0, graph=Graph(), log=Log(),
                                 act=lambda j, what: None)
    started = []
    settings = SimpleNamespace(task=task, joints=JOINTS, limits=limits)
    return Commands(settings, planner, ticker, supervisor, started.append), started


def measured(commands, t_ns: int = 0, q: float = 0.2) -> None:
    """A tick at ``t_ns`` with every joint measured at ``q`` rad."""
    commands.ticker.take(t_ns, np.full(len(ALL_JOINTS), q), np.zeros(len(ALL_JOINTS)))
    commands.ticker.tick(t_ns)


def walking(commands) -> GaitTask:
    gait = GaitTask(JOINTS, GaitParams(), limits=commands.settings.limits)
    commands.planner.run(gait, 0, 'walk')
    return gait


def test_nothing_starts_stops_or_holds_before_the_first_joint_state():
    c, started = master()
    assert c.start() == (False, 'no joint state received yet') and started == []
    assert c.stop() == (False, 'no joint state received yet')
    assert c.hold() == (False, 'nothing to hold yet')
    assert c.planner.task is None


def test_start_starts_the_task_at_the_first_setpoint_not_sent_without_waiting_for_slaves():
    c, started = master('walk')
    measured(c)
    assert c.start() == (True, "task 'walk' started")
    assert started == [c.ticker.next_change_ns] == [10 * MS]
    assert not c.supervisor.awaiting


def test_stop_holds_the_measured_positions_from_the_last_tick():
    c, _started = master()
    measured(c, t_ns=5 * MS, q=0.3)
    assert c.stop() == (True, 'stopped: holding the measured positions')
    assert c.planner.task_name == 'hold' and c.planner.task_start_ns == 5 * MS
    assert c.planner.task.positions_rad.tolist() == [0.3] * len(JOINTS)


def test_hold_keeps_the_current_desired_positions():
    c, _started = master()
    measured(c, q=0.3)
    desired = c.planner.last_desired.copy()
    walking(c)
    assert c.hold() == (True, 'holding the current desired positions')
    assert c.planner.task_name == 'hold'
    assert c.planner.task.positions_rad.tolist() == desired.tolist()


def test_a_turn_is_only_for_a_walk_under_way_and_says_when_it_starts():
    c, _started = master()
    measured(c)
    assert c.turn() == (False, 'not walking: no turn')
    walking(c)
    assert c.turn() == (True, 'turn: hip yaw +0.300 rad for 0.60 s from task time 0.010 s')
    assert c.turn() == (False, 'a turn is already under way until 0.610 s')
    c.planner.run(c.planner.task, -10**10, 'walk')  # the walk is over
    assert c.turn() == (False, 'not walking: no turn')


def test_enable_is_refused_with_the_supervisors_reason_and_changes_nothing():
    c, _started = master()
    measured(c, q=0.3)
    walking(c)
    c.supervisor.watch.lost.add(KNEE)
    c.supervisor.lost_at_ns = 0
    assert c.enable(1.0) == (False, f"slaves still lost: ['{KNEE}']")
    assert c.planner.task_name == 'walk' and c.supervisor.lost_at_ns == 0
    assert c.supervisor.graph.transitions == []


def test_enable_reactivates_the_slaves_and_holds_the_measured_posture():
    c, _started = master()
    measured(c, t_ns=5 * MS, q=0.3)
    c.supervisor.lost_at_ns, c.supervisor.braked = 0, True
    assert c.enable(0.0) == (True, 'slaves enabled, holding the measured posture')
    assert c.supervisor.lost_at_ns is None and not c.supervisor.braked
    assert c.supervisor.graph.transitions == [(j, 'activate') for j in JOINTS]
    assert c.planner.task_name == 'hold' and c.planner.task_start_ns == 5 * MS
    assert c.planner.task.positions_rad.tolist() == [0.3] * len(JOINTS)


def trajectory(position_rad: float) -> JointTrajectory:
    point = JointTrajectoryPoint(positions=[position_rad], time_from_start=Duration(sec=1))
    return JointTrajectory(joint_names=[KNEE], points=[point])


def test_a_trajectory_runs_from_the_next_tick_once_a_state_was_seen():
    c, _started = master()
    with pytest.raises(InvalidInputError,
                       match='^trajectory received before the first joint state: ignored$'):
        c.trajectory(trajectory(0.5))
    measured(c)
    with pytest.raises(InvalidInputError, match=r'^trajectory rejected: point 0: '
                                                r'right_knee_pitch = 9.0 outside'):
        c.trajectory(trajectory(9.0))
    assert c.ticker.pending_trajectory is None
    c.trajectory(trajectory(0.5))
    assert c.ticker.pending_trajectory is not None


@pytest.mark.parametrize('value', [True, '0.6', None])
def test_a_gait_period_must_be_a_number(value):
    c, _started = master()
    with pytest.raises(InvalidInputError, match='^gait_period_s must be a number, got '):
        c.gait_period(value)
    assert c.ticker.pending_period_s is None


def test_a_gait_period_is_checked_against_the_walk_and_applied_at_the_next_tick():
    c, _started = master()
    measured(c)
    c.gait_period(1)  # not walking: kept for a walk
    assert c.ticker.pending_period_s == 1.0 and type(c.ticker.pending_period_s) is float
    walking(c)
    with pytest.raises(InvalidInputError, match='^gait period must be finite and > 0 s'):
        c.gait_period(-1.0)
    assert c.ticker.pending_period_s == 1.0


def test_a_trigger_handler_answers_the_decision():
    response = trigger_handler(lambda: (False, 'why not'))(None, SimpleNamespace())
    assert (response.success, response.message) == (False, 'why not')
