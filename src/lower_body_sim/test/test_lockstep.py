"""The lockstep barrier and its re-send schedule."""
from __future__ import annotations

import numpy as np
import pytest
from lower_body_sim.lockstep import ResendBackoff, StepBarrier

JOINTS = ('a', 'b', 'c')


def test_a_step_completes_only_with_every_answer_for_that_step():
    barrier = StepBarrier(('a', 'b'), JOINTS)
    barrier.open(1_000_000)
    assert not barrier.offer('a', 1_000_000, 1.5)
    assert not barrier.offer('b', 0, 9.0)          # an answer to an older step
    assert not barrier.offer('a', 1_000_000, 7.0)  # a duplicate (a re-sent step answered again)
    assert barrier.answered == 1                   # neither counted as an answer
    assert barrier.offer('b', 1_000_000, -2.0)
    assert barrier.answered == 2
    assert np.array_equal(barrier.efforts(), [1.5, -2.0, 0.0])
    assert barrier.ignored == 2


def test_a_lost_answer_is_re_sent_for_after_the_first_period_then_at_doubling_intervals():
    backoff = ResendBackoff(first_s=0.01, max_s=0.04, now_s=0.0)
    checks = np.arange(0.0, 0.2, 0.001)
    sent = [t for t in checks if backoff.due(t)]
    # due at 10 ms, then 20, 40, 40, 40 ms later (capped), to the 1 ms grid of the checks
    assert np.allclose(sent, [0.010, 0.030, 0.070, 0.110, 0.150, 0.190], atol=1.001e-3)
    assert np.all(np.diff(sent)[2:] < 0.04 + 1.001e-3)
    assert backoff.resent == len(sent)


def test_progress_restarts_the_schedule_at_the_first_period():
    backoff = ResendBackoff(first_s=0.01, max_s=0.1, now_s=0.0)
    assert backoff.due(0.010) and not backoff.due(0.020)
    backoff.progressed(0.021)
    assert not backoff.due(0.030)
    assert backoff.due(0.031)


def test_a_schedule_with_a_cap_below_its_first_period_is_refused():
    with pytest.raises(ValueError, match='first_s <= max_s'):
        ResendBackoff(first_s=0.1, max_s=0.01, now_s=0.0)
