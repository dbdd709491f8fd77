"""A second node claiming a name of the stack is found while it runs
(lower_body_runtime.duplicates).

A master started beside a running one refuses to start: one line, a non-zero exit code,
and the first master runs on. On one host the name's lock refuses it; from another host
(stood in for by a lock directory of its own) the first master's claim does. Two nodes of
one name that started together both report ERROR on /diagnostics, and a master that hears
of it stops the motion. Every wait polls a condition, with a generous deadline, never a
fixed time.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lower_body_master.node import MasterNode
from lower_body_msgs_py import topics
from lower_body_runtime import qos
from lower_body_runtime.duplicates import (
    CLAIMS_TOPIC,
    EXIT_CODE,
    LOCK_DIR_ENV,
    Claim,
    DuplicateGuard,
)
from rclpy.parameter import Parameter
from std_msgs.msg import String

pytestmark = pytest.mark.dds
BIN = Path(sys.executable).parent
DEADLINE_S = 120.0
MASTER = [str(BIN / 'master'), '--ros-args', '-p', 'joints:=[right_knee_pitch]',
          '-p', 'task:=none']


def spin_until(executor, done, what: str) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not done():
        assert time.monotonic() < deadline, f'not within {DEADLINE_S} s: {what}'
        executor.spin_once(timeout_sec=0.05)


@pytest.fixture
def listener(context):
    """A node of the test's own hearing the claims, and its executor."""
    node = rclpy.create_node('claims_listener', context=context)
    heard: list[Claim] = []
    node.create_subscription(String, CLAIMS_TOPIC, lambda m: heard.append(Claim.decode(m.data)),
                             qos.NAME_CLAIM_READER)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield executor, heard
    executor.shutdown()
    node.destroy_node()


@pytest.mark.parametrize('host', ['same', 'other'])
def test_a_master_started_beside_a_running_one_refuses_to_start(listener, host, tmp_path):
    executor, heard = listener
    env = None if host == 'same' else {**os.environ, LOCK_DIR_ENV: str(tmp_path)}
    first = subprocess.Popen(MASTER, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True)
    try:
        def announced() -> bool:
            assert first.poll() is None, f'the first master ended: {first.communicate()[1]}'
            return any(c and c.pid == first.pid for c in heard)

        spin_until(executor, announced, 'the first master announced its start')
        try:
            second = subprocess.run(MASTER, capture_output=True, text=True,
                                    timeout=DEADLINE_S, env=env)
        except subprocess.TimeoutExpired as err:  # say which claims it heard
            pytest.fail(f'the second master ran on for {DEADLINE_S} s; claims heard here: '
                        f'{heard}; its stderr: {err.stderr!r}')
        assert second.returncode == EXIT_CODE, second.stderr[-2000:]
        assert 'master: another node named /master is already running (pid ' \
            f'{first.pid} on ' in second.stderr, second.stderr[-2000:]
        assert 'this one refuses to start' in second.stderr
        assert 'Traceback' not in second.stderr
        assert first.poll() is None, 'the first master did not run on'
    finally:
        first.send_signal(signal.SIGINT)
        try:
            _out, err = first.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            first.kill()
            _out, err = first.communicate()
    assert first.returncode == 0, err[-2000:]
    assert 'refuses' not in err


class Twin:
    """A node of one name with its own context (as if in a process of its own), and the
    guard ``run_node`` gives it, started at ``start_ns``."""

    def __init__(self, start_ns: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('twin', context=self.context)
        # as on two hosts: no host lock, which would refuse the second at once
        self.guard = DuplicateGuard('twin', self.node, start_ns, host_lock=False)

    def close(self) -> None:
        self.guard.close()
        self.node.destroy_node()
        self.context.try_shutdown()


def test_two_nodes_started_together_both_report_an_error_and_the_master_stops(context):
    master = MasterNode(context=context, parameter_overrides=[
        Parameter('joints', value=['right_knee_pitch']),
        Parameter('task', value='none')])
    master_guard = DuplicateGuard('master', master, time.time_ns())  # as run_node wires it
    errors: dict[str, set[str]] = {}

    def on_diag(arr: DiagnosticArray) -> None:
        for s in arr.status:
            if s.name == 'node name /twin' and s.level == DiagnosticStatus.ERROR:
                errors.setdefault(s.name, set()).add(s.hardware_id + s.message)

    peer = rclpy.create_node('diag_listener', context=context)
    peer.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, qos.DIAGNOSTICS)
    start = time.time_ns()
    twins = [Twin(start), Twin(start + 20_000_000)]  # 20 ms apart: together
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    others = [rclpy.executors.SingleThreadedExecutor(context=t.context) for t in twins]
    try:
        executor.add_node(master)
        executor.add_node(peer)
        for ex, twin in zip(others, twins):
            ex.add_node(twin.node)

        def spin_all() -> None:
            for ex in others:
                ex.spin_once(timeout_sec=0.01)

        deadline = time.monotonic() + DEADLINE_S
        while not (master.supervisor.conflicts and
                   all('/twin' in t.guard.claims.conflicts for t in twins) and errors):
            assert time.monotonic() < deadline, 'the conflict was not seen everywhere'
            spin_all()
            executor.spin_once(timeout_sec=0.01)
        assert master.supervisor.conflicts == {'/twin'}
        assert master.supervisor.lost_at_ns is not None  # the motion is stopped
        assert all(t.guard.exit_code == 0 for t in twins)  # neither refuses
        spin_until_each_reported = time.monotonic() + DEADLINE_S
        while not all(t.guard._diag_pub is not None for t in twins):  # both report ERROR
            assert time.monotonic() < spin_until_each_reported, 'a twin did not report'
            spin_all()
        assert 'two nodes still claim' in master.commands.enable(time.monotonic())[1]
        # one leaves: the conflict is over for the other and for the master
        twins.pop().close()
        others.pop().shutdown()
        while master.supervisor.conflicts or twins[0].guard.claims.conflicts:
            assert time.monotonic() < deadline, 'the end of the conflict was not seen'
            spin_all()
            executor.spin_once(timeout_sec=0.01)
    finally:
        for ex in (executor, *others):
            ex.shutdown()
        for t in twins:
            t.close()
        peer.destroy_node()
        master_guard.close()
        master.destroy_node()
