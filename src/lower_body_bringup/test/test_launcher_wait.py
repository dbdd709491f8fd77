"""Launcher.wait when a node dies, on stand-in processes (no DDS): the death is reported at
once, the others keep running until the master exits or the crash wait ends (not at all
with exit_when_done off), and the exit code is non-zero."""
from __future__ import annotations

import io
import signal
import subprocess
import sys
import threading
import time

from lower_body_bringup.launcher import Child, Launcher, describe_exit, parse_args
from lower_body_bringup.stack import NodeSpec, StackSpec


def _child(role: str, name: str, seconds: float) -> Child:
    # Python's own SIGINT handling even where the harness started the tests with SIGINT
    # ignored (a background job): a node's process handles SIGINT itself (rclpy.init)
    cmd = [sys.executable, '-c', 'import signal, time; '
           f'signal.signal(signal.SIGINT, signal.default_int_handler); time.sleep({seconds})']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    reader = threading.Thread(target=proc.stdout.read, daemon=True)
    reader.start()
    return Child(NodeSpec(role, name, 'none', {}), proc, reader, cmd)


def _launcher(master_s: float, exit_when_done: bool = True, crash_wait_s: float = 10.0):
    log = io.StringIO()
    launcher = Launcher(StackSpec(exit_when_done=exit_when_done), log=log,
                        crash_wait_s=crash_wait_s)
    launcher.children = [_child('sim', 'lower_body_sim', 60), _child('master', 'master', master_s),
                         _child('slave', 'right_knee_pitch_slave', 60)]
    return launcher, log


def _kill_slave_soon(launcher, after_s: float = 0.3) -> threading.Timer:
    timer = threading.Timer(after_s, lambda: launcher.children[2].process.send_signal(
        signal.SIGKILL))
    timer.start()
    return timer


def test_the_exit_is_described_by_code_or_signal():
    assert describe_exit(2) == 'exit code 2'
    assert describe_exit(-9) == 'killed by SIGKILL (exit code -9)'
    assert parse_args(['--respawn']).respawn and not parse_args([]).respawn


def test_a_dead_slave_is_reported_and_the_rest_runs_until_the_master_exits():
    launcher, log = _launcher(master_s=2.0)
    _kill_slave_soon(launcher)
    start = time.monotonic()
    code = launcher.wait(timeout_s=30)
    took = time.monotonic() - start
    text = log.getvalue()
    assert code == 1
    assert 'launcher: right_knee_pitch_slave died, killed by SIGKILL (exit code -9)' in text
    assert 'launcher: right_knee_pitch_slave failed (exit code -9)' in text
    assert 1.9 <= took, f'stopped {took:.2f} s after the start: before the master exited'
    assert launcher.children[0].process.returncode == -signal.SIGINT  # stopped by the launcher


def test_the_rest_is_stopped_after_the_crash_wait_if_the_master_does_not_end_the_run():
    launcher, log = _launcher(master_s=60.0, crash_wait_s=1.0)
    _kill_slave_soon(launcher)
    start = time.monotonic()
    assert launcher.wait(timeout_s=30) == 1
    assert 1.2 <= time.monotonic() - start < 10.0
    assert 'the master did not end the run within 1 s of the failure' in log.getvalue()


def test_keep_running_waits_past_the_crash_wait_for_ctrl_c():
    launcher, log = _launcher(master_s=60.0, exit_when_done=False, crash_wait_s=0.5)
    _kill_slave_soon(launcher)
    threading.Timer(2.0, lambda: setattr(launcher, '_stopping', True)).start()
    start = time.monotonic()
    assert launcher.wait(timeout_s=30) == 1
    assert time.monotonic() - start >= 1.9
    assert 'did not end the run' not in log.getvalue()


def test_a_normal_run_still_returns_0():
    launcher, _log = _launcher(master_s=0.5)
    assert launcher.wait(timeout_s=30) == 0
