"""What ``lower_body_launch`` starts for a command line (bringup.launcher, bringup.stack):
pure, no process started."""
from __future__ import annotations

import pytest
from lower_body_bringup.launcher import parse_args, spec_from_args


def _params(argv: list[str]) -> dict[str, dict]:
    return {spec.role if spec.role != 'slave' else spec.name: spec.parameters
            for spec in spec_from_args(parse_args(argv)).nodes()}


def test_rt_priority_puts_the_1_khz_loop_under_fifo_and_leaves_the_master_alone():
    params = _params(['--clock-mode', 'realtime', '--rt-priority', '50'])
    slaves = [k for k in params if k.endswith('_slave')]
    assert len(slaves) == 5
    for name in ['sim', *slaves]:
        assert params[name]['realtime_priority'] == 50, name
    assert 'realtime_priority' not in params['master']


def test_without_rt_priority_no_node_asks_for_fifo():
    params = _params(['--clock-mode', 'realtime'])
    assert not any('realtime_priority' in p for p in params.values())


@pytest.mark.parametrize('value', ['-1', '100', 'high', '2.5'])
def test_an_rt_priority_outside_0_to_99_is_a_usage_error(value, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args(['--rt-priority', value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert '--rt-priority' in err and f'expected an integer in [0, 99], got {value!r}' in err


def test_rt_priority_with_a_recorder_is_refused_on_two_cpus_and_allowed_on_more():
    from lower_body_bringup.launcher import check_rt_priority

    args = parse_args(['--clock-mode', 'realtime', '--rt-priority', '50'])
    args.record = 'run.mcap'
    assert 'drop one of them' in check_rt_priority(args, cpus=2)
    assert check_rt_priority(args, cpus=8) == ''
    args.rt_priority = 0
    assert check_rt_priority(args, cpus=2) == ''
    lockstep = parse_args(['--rt-priority', '50', '--record', 'run.mcap'])  # ignored there
    assert check_rt_priority(lockstep, cpus=2) == ''


def test_in_lockstep_only_the_tools_follow_clock_and_the_loop_runs_on_the_state_stamps():
    """/clock at 100 Hz would wake every slave's and the master's Python thread for nothing
    but a diagnostics stamp; the tools stamp what they write with their clock, so they follow
    it."""
    params = _params(['--record', 'run.mcap', '--tf'])
    loop = [k for k in params if k.endswith('_slave')] + ['master']
    assert len(loop) == 6
    for name in loop:
        assert not params[name].get('use_sim_time', False), name
    for name in ('recorder', 'state_publisher'):
        assert params[name]['use_sim_time'] is True, name
    realtime = _params(['--clock-mode', 'realtime', '--record', 'run.mcap'])
    assert realtime['recorder']['use_sim_time'] is False


def test_the_base_goes_to_the_sim_only_off_the_fixed_base():
    """The default (fixed) leaves every node's parameters as they were; --base planarized
    gives the sim its base, and the ground walk starts from its own standing posture."""
    assert 'base' not in _params([])['sim']
    params = _params(['--legs', 'both', '--base', 'planarized', '--task', 'ground_walk'])
    assert params['sim']['base'] == 'planarized'
    assert params['master']['task'] == 'ground_walk'
    knees = [params['sim']['initial_positions'][k] for k in (3, 8)]
    assert knees[0] == knees[1] and 0.5 < knees[0] < 0.7  # bent, the feet flat


@pytest.mark.parametrize('argv', [['--task', 'ground_walk', '--legs', 'both'],
                                  ['--task', 'ground_walk', '--base', 'planarized']])
def test_the_ground_walk_without_a_ground_or_both_legs_is_a_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args(argv)
    assert exc.value.code == 2
    assert 'needs --legs both and --base planarized or floating' in capsys.readouterr().err


def test_the_sag_compensation_is_the_masters_and_off_by_default():
    assert 'link_compensation' not in _params([])['master']  # the master's default: none
    assert _params(['--link-compensation', 'sag'])['master']['link_compensation'] == 'sag'
    assert 'link_compensation' not in _params(['--link-compensation', 'sag'])['sim']
