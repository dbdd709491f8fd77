"""Each loop topic is taken only from the writer that belongs there
(lower_body_runtime.senders), through the real processes, in lockstep and in real time.

While the right leg holds, a foreign participant (a plain rclpy node named 'intruder')
publishes, correctly stamped and at about 1 kHz: 1e6 N·m on the knee's effort-command
topic, set-points 1 rad away to the hip pitch's slave, and joint states 1 rad off on
/joint_states and /lower_body/task_joint_states. Every joint stays within 0.1° of where it
held, and the sim, the two slaves and the master name the intruder's writers on
/diagnostics. Both paths: compiled (the checks in C, in the receive thread) and
LOWER_BODY_ACCELERATION=python (the executor's ctypes take; in lockstep, where a loaded
host's missed deadlines move no joint). Then (lockstep, compiled) a second knee slave and a
second master, started as node processes under the stack's names, refuse to start, and
still no joint moves. The figures (excursions, detection times) are printed (pytest -s).
"""
from __future__ import annotations

import re
import subprocess
import time

import pytest
from lower_body_bringup.launcher import Launcher, LogLines, command
from lower_body_bringup.stack import StackSpec
from lower_body_runtime.duplicates import EXIT_CODE

from ..support.intruder import Intruder

pytestmark = pytest.mark.dds
KNEE, HIP = 'right_knee_pitch', 'right_hip_pitch'
ATTACK_S = 1.0
LOG_TIME = re.compile(r'\[(?:ERROR|WARN|INFO)\] \[(\d+\.\d+)\]')


def wait_for(done, timeout_s: float, what: str, lines=()) -> None:
    end = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < end, f'not within {timeout_s} s: {what}\n' + '\n'.join(
            list(lines)[-30:])
        time.sleep(0.02)


def logged(lines, text: str) -> float | None:
    """The ROS log time of the first line containing ``text``."""
    for line in list(lines):
        m = LOG_TIME.search(line)
        if text in line and m:
            return float(m.group(1))
    return None


@pytest.mark.parametrize(('clock_mode', 'acceleration'), [
    ('lockstep', 'compiled'), ('realtime', 'compiled'), ('lockstep', 'python')])
def test_a_foreign_writer_moves_no_joint_and_is_named_on_diagnostics(
        context, clock_mode, acceleration, monkeypatch):
    monkeypatch.setenv('LOWER_BODY_ACCELERATION', acceleration)  # the nodes' paths
    lines = LogLines()
    launcher = Launcher(StackSpec(clock_mode=clock_mode, task='hold', exit_when_done=False),
                        log=lines)
    launcher.start()
    intruder = Intruder(context, clock_mode, KNEE, HIP)
    try:
        ready = 'every slave is up' if clock_mode == 'realtime' else 'every subscriber is here'
        wait_for(lambda: logged(lines, ready) is not None, 60, ready, lines)
        wait_for(lambda: len(intruder.rows) > 300, 20, 'the sim states heard here', lines)
        wait_for(lambda: all(intruder.pubs[k].get_subscription_count()
                             for k in ('effort', 'setpoint', 'states', 'task_states')), 20,
                 "the intruder's writers matched", lines)
        gids = {k: intruder.gid(k) for k in ('effort', 'setpoint', 'states', 'task_states')}
        since = time.monotonic()
        wall_since = time.time()
        intruder.attack('effort', 'setpoint', 'states')
        time.sleep(ATTACK_S)
        excursion = intruder.excursion_deg(since)
        run = f'{clock_mode} {acceleration}'
        print(f'\n{run}: {intruder.sent} forged rounds in {ATTACK_S} s; largest excursion '
              '[deg]: ' + ', '.join(f'{j} {x:.4f}' for j, x in excursion.items() if x > 0))
        expected = {'lower_body_sim': gids['effort'],
                    f'joint_slave: {HIP}': gids['setpoint'],
                    f'joint_slave: {KNEE}': gids['states'],
                    'lower_body_master': gids['task_states']}

        def named() -> bool:
            return all(gid in intruder.status.get(name, {}).get('foreign_writers', '')
                       for name, gid in expected.items())
        wait_for(named, 5, f'diagnostics naming {expected}: {intruder.status}', lines)
        detection = {kind: logged(lines, f'foreign writer {gid}') for kind, gid in gids.items()}
        print(f'{run}: detection after the first forged sample [s]: ' + ', '.join(
            f'{k} {t - wall_since:.3f}' for k, t in detection.items() if t is not None))
        assert intruder.sent >= 100, 'the intruder hardly published'  # 1 kHz on an idle host
        assert max(excursion.values()) < 0.1, excursion
        for name in expected:
            assert intruder.status[name]['_level'] == '2', (name, intruder.status[name])
        assert 'intruder' in intruder.status['lower_body_sim']['foreign_writers']
        assert launcher.children and all(c.process.poll() is None for c in launcher.children)
        if (clock_mode, acceleration) == ('lockstep', 'compiled'):
            duplicates_refused(launcher, intruder)
    finally:
        intruder.close()
        launcher.stop()


def duplicates_refused(launcher: Launcher, intruder: Intruder) -> None:
    """A second knee slave and a second master beside the running stack: each refuses to
    start (exit code 3, naming the node that holds its name), and no joint moves."""
    since = time.monotonic()
    for spec, args in (
            (next(c.spec for c in launcher.children if c.spec.parameters.get('joint') == KNEE),
             ['-p', f'joint:={KNEE}']),
            (next(c.spec for c in launcher.children if c.spec.role == 'master'), [])):
        second = subprocess.run(command(spec, []) + args, capture_output=True, text=True,
                                timeout=120)
        assert second.returncode == EXIT_CODE, second.stderr[-2000:]
        assert f'another node named /{spec.name} is already running' in second.stderr
        print(f'\nsecond {spec.name}: ' + second.stderr.strip().splitlines()[-1])
    excursion = intruder.excursion_deg(since)
    assert max(excursion.values()) < 0.1, excursion
    assert all(c.process.poll() is None for c in launcher.children)
