"""Real-time scheduling of a loop node (lower_body_runtime.scheduling).

SCHED_FIFO is applied in child processes only: the test session itself must stay on the
default scheduler.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from lower_body_runtime import scheduling

#: SCHED_FIFO threads at 1 kHz would starve a test beside them, and be starved by it.
pytestmark = pytest.mark.realtime


def _kernel_grants_fifo(priority: int = 20) -> bool:
    """Asked of the kernel by a child (root without CAP_SYS_NICE is refused too)."""
    return subprocess.run([sys.executable, '-c', 'import os; os.sched_setscheduler(0, '
                           f'os.SCHED_FIFO, os.sched_param({priority}))'],
                          capture_output=True, timeout=60).returncode == 0


needs_fifo = pytest.mark.skipif(not _kernel_grants_fifo(),
                                reason='SCHED_FIFO 20 refused here (no CAP_SYS_NICE, '
                                       'RLIMIT_RTPRIO < 20)')


def _policies(pid: int) -> dict[int, int]:
    """The scheduling policy of every thread of ``pid`` (/proc, field 41)."""
    out = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            stat = open(f'/proc/{pid}/task/{tid}/stat').read()
        except FileNotFoundError:
            continue
        out[int(tid)] = int(stat[stat.rindex(')') + 2:].split()[38])
    return out


@pytest.mark.parametrize('value', [-1, 100, 1.5, True, 'high', None])
def test_a_priority_outside_0_to_99_or_not_an_integer_is_refused(value):
    with pytest.raises(ValueError, match=r'realtime_priority must be an integer in \[0, 99\]'):
        scheduling.check_priority(value)


def test_priority_0_is_not_a_fifo_priority():
    with pytest.raises(ValueError, match='default scheduler'):
        scheduling.use_fifo(0)


@needs_fifo
def test_use_fifo_switches_every_thread_of_the_process_and_new_threads_inherit_it():
    body = textwrap.dedent('''
        import os, threading
        from lower_body_runtime import scheduling
        stop = threading.Event()
        before = threading.Thread(target=stop.wait); before.start()
        result = scheduling.use_fifo(10)
        after = threading.Thread(target=stop.wait); after.start()
        tids = scheduling.thread_ids()
        policies = {os.sched_getscheduler(t) for t in tids}
        print(result.threads, len(tids), sorted(policies), os.sched_getparam(0).sched_priority)
        stop.set()
    ''')
    out = subprocess.run([sys.executable, '-c', body], capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()
    switched, threads, policies, priority = int(out[0]), int(out[1]), out[2], int(out[3])
    assert switched == threads - 1  # every thread but the one started after the switch
    assert policies == f'[{os.SCHED_FIFO}]'  # that one inherited it
    assert priority == 10
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this session is untouched


def test_without_permission_nothing_changes_and_the_reason_is_given(monkeypatch):
    calls = []

    def refuse(tid, policy, param):
        calls.append(tid)
        raise PermissionError(1, 'Operation not permitted')

    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    result = scheduling.use_fifo(50)
    assert result.threads == 0 and len(calls) == 1
    assert 'RLIMIT_RTPRIO' in result.refused
    assert result.describe().startswith('SCHED_FIFO 50 refused (')
    assert result.describe().endswith('default scheduler')


@needs_fifo
@pytest.mark.dds
@pytest.mark.parametrize('clock_mode, fifo', [('realtime', True), ('lockstep', False)])
def test_a_real_time_sim_runs_every_thread_under_fifo_and_a_lockstep_one_ignores_it(
        tmp_path, clock_mode, fifo):
    params = tmp_path / 'sim.yaml'
    params.write_text('lower_body_sim:\n  ros__parameters:\n'
                      f'    clock_mode: {clock_mode}\n    realtime_priority: 20\n')
    log = tmp_path / 'sim.log'
    with open(log, 'wb') as out:
        proc = subprocess.Popen([sys.executable, '-m', 'lower_body_sim.node', '--ros-args',
                                 '--params-file', str(params)], stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while 'driven joints' not in log.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            time.sleep(0.1)
        policies = _policies(proc.pid)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    text = log.read_text()
    assert proc.returncode == 0, text
    if fifo:
        assert set(policies.values()) == {os.SCHED_FIFO}, policies
        assert 'lower_body_sim: SCHED_FIFO 20 on' in text
    else:
        assert set(policies.values()) == {os.SCHED_OTHER}, policies
        assert 'realtime_priority 20 ignored in lockstep' in text
