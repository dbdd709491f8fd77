"""The master's /diagnostics status (lower_body_master.diagnostics): its keys, values and
level, as tools and users read them."""
from __future__ import annotations

from types import SimpleNamespace

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from lower_body_master.diagnostics import master_diagnostics, master_status
from lower_body_master.rejections import FUTURE_STAMPS, TRAJECTORIES, Rejections

KEYS = ['task', 'task_start_ns', 'ticks', 'rejected_inputs',
        'rejected_joint_states', 'last_rejected_joint_states',
        'rejected_future_stamps', 'last_rejected_future_stamps',
        'rejected_trajectories', 'last_rejected_trajectories',
        'grid_restarts', 'silent_slaves', 'lost_slaves', 'braked', 'name_conflicts']
NONE = Rejections(1.0)


RUNNING = object()  # a planner's task


def planner(name='paper', start_ns=1_000_000, task=RUNNING):
    return SimpleNamespace(task_name=name, task_start_ns=start_ns, task=task)


def status_of(of=None, **given) -> DiagnosticStatus:
    """The master's status of the planner ``of`` with nothing to report but ``given``."""
    kw = {'ticks': 0, 'rejections': NONE, 'grid_restarts': 0, 'silent': set(), 'lost': set(),
          'braked': False, **given}
    return master_status(of or planner(), **kw)


def values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_every_value_is_reported_as_a_string_in_a_fixed_order():
    rejected = Rejections(1.0)
    for _ in range(2):
        rejected.record(FUTURE_STAMPS, 'stamped too late', 0.0)
    rejected.record(TRAJECTORIES, 'trajectory rejected: too fast', 0.0)
    status = master_status(planner(), ticks=12, rejections=rejected, grid_restarts=1,
                           silent={'b', 'a'}, lost=set(), braked=False)
    assert [kv.key for kv in status.values] == KEYS
    assert values(status) == {'task': 'paper', 'task_start_ns': '1000000', 'ticks': '12',
                              'rejected_inputs': '3', 'rejected_joint_states': '0',
                              'last_rejected_joint_states': '',
                              'rejected_future_stamps': '2',
                              'last_rejected_future_stamps': 'stamped too late',
                              'rejected_trajectories': '1',
                              'last_rejected_trajectories': 'trajectory rejected: too fast',
                              'grid_restarts': '1', 'silent_slaves': 'a,b',
                              'lost_slaves': '', 'braked': 'False', 'name_conflicts': ''}
    assert (status.name, status.message) == ('lower_body_master', 'paper')


def test_no_task_yet_has_no_start():
    status = status_of(planner('idle', 0, None))
    assert values(status)['task_start_ns'] == 'None'


def test_the_level_is_ok_warn_while_a_lease_lapsed_and_error_while_a_slave_is_lost():
    def level(silent, lost):
        return status_of(silent=silent, lost=lost).level
    assert level(set(), set()) == DiagnosticStatus.OK
    assert level({'knee'}, set()) == DiagnosticStatus.WARN
    assert level({'knee'}, {'knee'}) == DiagnosticStatus.ERROR  # lost: no longer "silent"
    assert level({'knee', 'hip'}, {'knee'}) == DiagnosticStatus.ERROR


def test_two_nodes_claiming_one_name_are_an_error_naming_it():
    status = status_of(conflicts={'/right_knee_pitch_slave', '/master'})
    assert status.level == DiagnosticStatus.ERROR
    assert values(status)['name_conflicts'] == '/master,/right_knee_pitch_slave'


def test_a_lost_slave_is_listed_as_lost_not_silent():
    status = status_of(planner('hold'), ticks=1, silent={'hip', 'knee'}, lost={'knee'},
                       braked=True)
    assert values(status)['silent_slaves'] == 'hip'
    assert values(status)['lost_slaves'] == 'knee' and values(status)['braked'] == 'True'


def test_the_array_carries_the_status_at_the_stamp_given():
    status = status_of()
    arr = master_diagnostics(Time(sec=2, nanosec=5), status)
    assert arr.status == [status] and (arr.header.stamp.sec, arr.header.stamp.nanosec) == (2, 5)
