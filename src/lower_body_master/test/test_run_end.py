"""When a run ends (lower_body_master.run_end): a finished task once settled (exit code 0),
a run stopped by a lost slave once braked and settled (exit code 1, exit_when_done only)."""
from __future__ import annotations

from types import SimpleNamespace

import pytest
from lower_body_master.run_end import RunEnd

MS = 1_000_000
SETTLE_S, BRAKE_AFTER_S = 0.2, 0.5


class Log:
    def __init__(self):
        self.lines: list[tuple[str, str]] = []

    def info(self, msg):
        self.lines.append(('info', msg))

    def error(self, msg):
        self.lines.append(('error', msg))


class Task:
    """A planner whose task ``name`` ends at ``end_ns``."""

    def __init__(self, name: str, end_ns: int):
        self.task_name, self.end_ns = name, end_ns

    def task_done(self, t_ns: int) -> bool:
        return t_ns >= self.end_ns


def run_end(exit_when_done: bool = True):
    log, shutdowns = Log(), []
    end = RunEnd(exit_when_done, SETTLE_S, BRAKE_AFTER_S, log, lambda: shutdowns.append(1))
    return end, log, shutdowns


def slaves(braked: bool = False, lost_at_ns: int | None = None, lost=()):
    return SimpleNamespace(braked=braked, lost_at_ns=lost_at_ns, lost=set(lost), conflicts=set())


def test_a_finished_task_is_logged_once_and_ends_the_run_once_settled():
    end, log, shutdowns = run_end()
    planner, ok = Task('paper', 1000 * MS), slaves()
    for t_ms in range(990, 1200):
        end.check(t_ms * MS, planner, ok)
    assert log.lines == [('info', "master: task 'paper' finished at 1.000 s")]
    assert shutdowns == []
    end.check(1200 * MS, planner, ok)
    assert log.lines[-1] == ('info', 'master: done, shutting down') and shutdowns == [1]
    assert end.exit_code == 0


def test_without_exit_when_done_a_finished_task_only_is_logged():
    end, log, shutdowns = run_end(exit_when_done=False)
    for t_ms in range(1000, 3000, 5):
        end.check(t_ms * MS, Task('walk', 1000 * MS), slaves())
    assert log.lines == [('info', "master: task 'walk' finished at 1.000 s")]
    assert shutdowns == [] and end.exit_code == 0


@pytest.mark.parametrize('name', ['idle', 'hold'])
def test_standing_still_never_finishes(name):
    end, log, shutdowns = run_end()
    end.check(10**10, Task(name, 0), slaves())
    assert log.lines == [] and shutdowns == []


def test_a_new_task_or_trajectory_is_not_done():
    end, log, _shutdowns = run_end(exit_when_done=False)
    end.check(1000 * MS, Task('paper', 1000 * MS), slaves())
    end.restart()
    end.check(2000 * MS, Task('trajectory', 2000 * MS), slaves())
    assert [m for _, m in log.lines] == ["master: task 'paper' finished at 1.000 s",
                                         "master: task 'trajectory' finished at 2.000 s"]


def test_a_run_stopped_by_a_lost_slave_ends_braked_and_settled_with_exit_code_1():
    end, log, shutdowns = run_end()
    planner = Task('hold', 0)
    lost_at = 1000 * MS
    assert not end.stopped_by_fault(lost_at + 400 * MS, slaves(False, lost_at, ['a']))
    held = slaves(True, lost_at, ['knee', 'hip'])
    for t_ms in range(1500, 1700):
        end.check(t_ms * MS, planner, held)
        assert shutdowns == [], t_ms
    end.check(1700 * MS, planner, held)
    assert end.exit_code == 1 and shutdowns == [1]
    assert log.lines == [('error', 'master: the task was stopped by a lost slave (still lost: '
                                   'hip, knee) and the slaves are braked; ending the run '
                                   '(exit_when_done), exit code 1')]
    end.check(1800 * MS, planner, held)
    assert shutdowns == [1] and len(log.lines) == 1  # once


def test_a_stopped_run_ends_even_if_the_slave_came_back_meanwhile():
    end, log, _shutdowns = run_end()
    end.check(2000 * MS, Task('hold', 0), slaves(True, 1000 * MS))
    assert end.exit_code == 1 and 'still lost: none now' in log.lines[0][1]


def test_a_stopped_task_does_not_count_as_finished_while_it_settles():
    end, log, shutdowns = run_end()
    end.check(1600 * MS, Task('paper', 1000 * MS), slaves(True, 1000 * MS, ['knee']))
    assert log.lines == [] and shutdowns == []


def test_without_exit_when_done_the_brakes_hold_until_enable():
    end, log, shutdowns = run_end(exit_when_done=False)
    held = slaves(True, 1000 * MS, ['knee'])
    assert not end.stopped_by_fault(10**10, held)
    end.check(10**10, Task('hold', 0), held)
    assert end.exit_code == 0 and shutdowns == [] and log.lines == []
