"""Malformed parameter and configuration files fail at start-up, cleanly.

Each case runs a real console script (``.venv/bin/slave``, ``sim``, ``master``) as a
subprocess with a bad ``--params-file`` or a bad actuator YAML (through
``LOWER_BODY_DESCRIPTION_DIR`` pointing at a copied description directory), and asserts:

* the process exits by itself with a non-zero code (it never starts spinning);
* its stderr names the parameter (or the file and its dotted key) and what was expected;
* no Python ``Traceback`` leaks.

Two families: values our validators see (``lower_body_runtime.params``,
``lower_body_description.actuators`` -> :class:`ConfigError`), and files rcl itself rejects
while parsing ``--ros-args`` in ``rclpy.init`` (YAML syntax, mixed-type lists, a missing
file): rcl prints its own error naming the file, and ``runtime.run_node`` (every node's
``main()``) turns rclpy's ``RCLError`` into one line and exit code 2.

All cases start concurrently (a process mostly waits for the loaded CPU), each with a
wall-time limit.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml
from lower_body_description.paths import description_dir
from lower_body_msgs_py.joints import ALL_JOINTS

BIN = Path(sys.executable).parent
TIMEOUT_S = 120.0


@dataclass(frozen=True)
class Case:
    """One bad start: the script, the parameter YAML text (node key included), the actuator
    YAML edit, and the substrings stderr must contain."""

    script: str
    params: str | None
    expect: tuple[str, ...]
    actuators: str | None = None        # replacement text of config/actuators.yaml
    extra_args: tuple[str, ...] = ()
    xfail: str | None = None
    env: dict = field(default_factory=dict)


def _slave(body: str) -> str:
    return 'joint_slave:\n  ros__parameters:\n' + body


GOOD_SLAVE = _slave('    joint: right_knee_pitch\n')


def _actuators_with(edit) -> str:
    """The shipped actuator YAML with ``edit(records)`` applied to its mapping."""
    data = yaml.safe_load((description_dir() / 'config' / 'actuators.yaml').read_text())
    edit(data['actuators'])
    return yaml.safe_dump(data)


def _drop(joint: str, key: str):
    return lambda acts: acts[joint].pop(key)


def _set(joint: str, key: str, value):
    def edit(acts):
        acts[joint][key] = value
    return edit


CASES: dict[str, Case] = {
    # --- rcl parses the file: values reach our validators -> ConfigError ---------------------
    'slave_wrong_type': Case('slave', _slave('    joint: right_knee_pitch\n'
                                             '    hold_timeout_s: "abc"\n'),
                             ('hold_timeout_s', 'expected a finite number', "'abc'")),
    'slave_unknown_joint': Case('slave', _slave('    joint: left_elbow\n'),
                                ("'joint'", 'left_elbow', 'expected one of')),
    'slave_negative_timeout': Case('slave', _slave('    joint: right_knee_pitch\n'
                                                   '    brake_timeout_s: -1.0\n'),
                                   ('brake_timeout_s', 'expected a number > 0', '-1.0')),
    'slave_missing_joint': Case('slave', _slave('    mode: ppd\n'),
                                ("'joint'", 'expected a non-empty string')),
    'slave_bad_choice': Case('slave', _slave('    joint: right_knee_pitch\n'
                                             '    clock_mode: sometimes\n'),
                             ('clock_mode', "one of ['lockstep', 'realtime']", 'sometimes')),
    'sim_wrong_length': Case('sim', 'lower_body_sim:\n  ros__parameters:\n'
                                    '    initial_positions: [0.0, 1.0]\n',
                             ('initial_positions', 'expected 10 numbers')),
    'master_unknown_joint': Case('master', 'master:\n  ros__parameters:\n'
                                           '    joints: [right_knee_pitch, right_elbow]\n',
                                 ("'joints'", 'expected distinct names', 'right_elbow')),
    'sim_priority_out_of_range': Case('sim', 'lower_body_sim:\n  ros__parameters:\n'
                                             '    clock_mode: realtime\n'
                                             '    realtime_priority: 120\n',
                                      ('realtime_priority', 'expected an integer in [0, 99]',
                                       '120')),
    'master_negative_rate': Case('master', 'master:\n  ros__parameters:\n'
                                           '    task_rate_hz: -200.0\n',
                                 ('task_rate_hz', 'expected a number > 0')),
    'master_rate_too_slow': Case('master', 'master:\n  ros__parameters:\n'
                                           '    task_rate_hz: 2.0\n',
                                 ('task_rate_hz', 'at least 10 Hz', '0.1 s')),
    'master_ground_walk_in_the_air': Case(
        'master', 'master:\n  ros__parameters:\n    task: ground_walk\n'
                  f'    joints: [{", ".join(ALL_JOINTS)}]\n',
        ("'base'", "planarized or floating for task 'ground_walk'", 'fixed')),
    'master_ground_walk_beyond_the_legs': Case(
        'master', 'master:\n  ros__parameters:\n    task: ground_walk\n    base: planarized\n'
                  f'    joints: [{", ".join(ALL_JOINTS)}]\n'
                  '    step_length_m: 0.3\n    swing_clearance_m: 0.1\n',
        ('step_length_m', 'beyond the legs', 'shorten the steps')),
    # --- the actuator YAML (lower_body_description) -> ConfigError naming the file ----------
    'actuators_missing_key': Case(
        'slave', GOOD_SLAVE,
        ('actuators.yaml', 'actuators.right_knee_pitch.current_limit_a',
         'this key to be present'),
        actuators=_actuators_with(_drop('right_knee_pitch', 'current_limit_a'))),
    'actuators_negative_inertia': Case(
        'slave', GOOD_SLAVE,
        ('actuators.yaml', 'actuators.right_hip_yaw.rotor_inertia_kg_m2',
         'expected a positive number', '-1.35e-05'),
        actuators=_actuators_with(_set('right_hip_yaw', 'rotor_inertia_kg_m2', -1.35e-05))),
    'actuators_wrong_type': Case(
        'sim', None,
        ('actuators.yaml', 'actuators.left_ankle_pitch.gear_ratio',
         'expected a number greater than 1', 'one hundred'),
        actuators=_actuators_with(_set('left_ankle_pitch', 'gear_ratio', 'one hundred'))),
    'actuators_yaml_syntax': Case(
        'slave', GOOD_SLAVE, ('actuators.yaml', "'actuators'", 'expected well-formed YAML'),
        actuators='actuators:\n  right_knee_pitch: {gear_ratio: 100\n'),
    # --- rcl rejects the file while parsing --ros-args (inside rclpy.init) -------------------
    'rcl_yaml_syntax': Case('slave', _slave('    joint: [unclosed\n'),
                            ('bad_params.yaml', 'parse', 'line 3')),
    'rcl_mixed_list': Case('master', 'master:\n  ros__parameters:\n'
                                     '    joints: [right_knee_pitch, 1]\n',
                           ('bad_params.yaml', 'Sequence should be of same type')),
    'rcl_missing_file': Case('slave', None, ('does_not_exist.yaml', 'Error opening YAML file'),
                             extra_args=('--params-file', 'does_not_exist.yaml')),
}


@dataclass(frozen=True)
class Outcome:
    returncode: int | None   # None: still running at the time limit (killed)
    stderr: str
    stdout: str


def _run(name: str, case: Case, root: Path) -> Outcome:
    folder = root / name
    folder.mkdir()
    args = [str(BIN / case.script), '--ros-args']
    if case.params is not None:
        (folder / 'bad_params.yaml').write_text(case.params)
        args += ['--params-file', 'bad_params.yaml']
    args += list(case.extra_args)
    env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0',
               ROS_LOG_DIR=str(folder / 'log'), **case.env)
    if case.actuators is not None:
        desc = folder / 'description'
        shutil.copytree(description_dir() / 'urdf', desc / 'urdf')
        (desc / 'config').mkdir()
        (desc / 'config' / 'actuators.yaml').write_text(case.actuators)
        env['LOWER_BODY_DESCRIPTION_DIR'] = str(desc)
    try:
        proc = subprocess.run(args, cwd=folder, env=env, capture_output=True, text=True,
                              timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        return Outcome(None, (exc.stderr or b'').decode(errors='replace')
                       if isinstance(exc.stderr, bytes) else exc.stderr or '',
                       str(exc.stdout or ''))
    return Outcome(proc.returncode, proc.stderr, proc.stdout)


@pytest.fixture(scope='module')
def outcomes(tmp_path_factory):
    root = tmp_path_factory.mktemp('bad_config')
    with ThreadPoolExecutor(max_workers=8) as pool:
        futures = {n: pool.submit(_run, n, c, root) for n, c in CASES.items()}
        return {n: f.result() for n, f in futures.items()}


def _params(name: str):
    case = CASES[name]
    marks = [pytest.mark.xfail(strict=True, reason=case.xfail)] if case.xfail else []
    return pytest.param(name, marks=marks, id=name)


@pytest.mark.parametrize('name', [_params(n) for n in CASES])
def test_bad_configuration_fails_at_start_with_the_named_error(outcomes, name):
    case, out = CASES[name], outcomes[name]
    text = out.stderr + out.stdout
    print(f'--- {name}: exit {out.returncode}\n{text.strip()}')
    assert out.returncode is not None, f'{case.script} still running after {TIMEOUT_S} s'
    assert out.returncode != 0
    for needle in case.expect:
        assert needle in text, f'{needle!r} missing from the output of {case.script}'
    assert 'Traceback' not in text


def test_a_good_file_is_accepted_by_the_same_validators():
    """Control case: the files the bad cases derive from load without error in-process."""
    from lower_body_description.actuators import load_actuators
    from lower_body_msgs_py.joints import ALL_JOINTS

    assert set(load_actuators()) == set(ALL_JOINTS)
    assert yaml.safe_load(GOOD_SLAVE)['joint_slave']['ros__parameters']['joint'] in ALL_JOINTS


@pytest.mark.parametrize('script,args,code,stream,wanted', [
    ('sim', ['--help'], 0, 'stdout',
     ['usage: sim [--help] [--ros-args', 'clock_mode = \'lockstep\': lockstep: step when all '
      'slaves answered', 'dt_s = 0.001: Physics step [s].']),
    ('master', ['-h'], 0, 'stdout', ['usage: master', 'setpoint_lookahead = 1']),
    ('slave', ['--help', '--ros-args', '-p', 'joint:=right_knee_pitch'], 0, 'stdout',
     ['usage: slave', "joint = 'right_knee_pitch'"]),
    ('slave', ['--help'], 2, 'stderr', ["key 'joint'", 'usage: slave',
                                         'must be set to list the others']),
])
def test_help_lists_every_parameter_with_its_value_and_description_and_stops(
        script, args, code, stream, wanted):
    """``NODE --help`` builds the node, prints each declared parameter (its value: the
    default or what ``--ros-args`` set, and its description) and exits without spinning; a
    node that needs a parameter first says which."""
    done = subprocess.run([str(BIN / script), *args], capture_output=True, text=True,
                          timeout=TIMEOUT_S)
    assert done.returncode == code, (done.stdout[-500:], done.stderr[-500:])
    text = getattr(done, stream)
    for piece in wanted:
        assert piece in text, (piece, text[-2000:])
    assert 'Traceback' not in done.stderr


def test_the_recorders_help_writes_no_file_and_leaves_a_recording_alone(tmp_path):
    """``lower_body_record --help`` lists its parameters without opening its output: a
    recording of the default name in the working folder is not overwritten."""
    kept = tmp_path / 'recording.mcap'
    kept.write_bytes(b'an earlier run')
    done = subprocess.run([str(BIN / 'lower_body_record'), '--help'], capture_output=True,
                          text=True, timeout=TIMEOUT_S, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-500:]
    assert "output = 'recording.mcap'" in done.stdout
    assert kept.read_bytes() == b'an earlier run'
    assert [p.name for p in tmp_path.iterdir()] == ['recording.mcap']
