"""Walking on the ground through the distributed stack (configuration W1): the sim on the
planarizer (``base: planarized``), the master's ``ground_walk`` task (footsteps, ZMP-preview
CoM, swing feet, leg IK), ten slaves, lockstep, in ``ppd`` and ``ctc`` (its feed-forward
from the planarized floating-base model with the pattern's contact wrenches).

Every figure is measured on the physics (the sim's ground truth, read by the test through
:class:`lower_body_bringup.ground_truth.GroundTruthLog`; no controller reads it): 20 steps
and the closing step without a fall, at least 1.5 m forward, slip below 1 cm per stance,
the ZMP from the foot wrenches inside the support polygon, and the same run again is the
same bit for bit. One walk per mode (10.7 s of sim time each) and a 3-s rerun.
"""
from __future__ import annotations

import numpy as np
import pytest
from lower_body_bringup.ground_truth import GroundTruthLog, walk_metrics
from lower_body_bringup.walk_configs import run, spec

STEPS = 20
#: The walk's figures are taken after the sim's first 0.1 s (the settle onto the soles).
START_S = 0.1
RERUN_STEPS = 3000


def _walk(mode: str, max_steps: int = 0) -> tuple[GroundTruthLog, object]:
    """The ground truth of one walk, and the master (destroyed; its counters readable)."""
    stack = spec('w1', mode, STEPS, sim={'max_steps': max_steps} if max_steps else None)
    log, master, _wall = run(stack, 300.0)
    return log, master


@pytest.fixture(scope='module')
def runs():
    return {mode: _walk(mode) for mode in ('ppd', 'ctc')}


@pytest.fixture(scope='module')
def walks(runs):
    return {mode: log for mode, (log, _master) in runs.items()}


@pytest.fixture(scope='module')
def metrics(walks):
    return {mode: walk_metrics(log, START_S) for mode, log in walks.items()}


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_twenty_steps_without_falling(metrics, runs, mode):
    m = metrics[mode]
    assert not m.fell, m.fall_reason
    assert m.steps >= STEPS + 1, m.touchdowns_s  # and the closing step
    assert m.min_height_fraction > 0.95
    # the feet alternate, each landing (the sole's load through 50 N) near its planned
    # touchdown on the pattern's clock (phase resets included): from the touchdown to the
    # other foot's lift-off 80 ms later, or just after
    landings = sorted((t, side) for side, ts in m.touchdowns_s.items() for t in ts)
    assert all(a[1] != b[1] for a, b in zip(landings, landings[1:]))
    task = runs[mode][1].planner.task
    for t, side in landings:
        planned = [s.touchdown_s for s in task.pattern.plan.swings if s.side == side]
        assert min(abs(task.pattern_time(t) - p) for p in planned) < 0.12, (t, side)


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_it_walks_at_least_one_and_a_half_metres(metrics, mode):
    m = metrics[mode]
    assert m.distance_m >= 1.5
    assert m.distance_m == pytest.approx(STEPS * 0.1, abs=0.05)  # the plan's pelvis: 2.0 m


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_the_stance_foot_does_not_slip(metrics, mode):
    assert metrics[mode].max_slip_m < 0.01, metrics[mode].slip_per_step_m


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_the_zmp_stays_in_the_support_polygon(metrics, mode):
    """The ZMP of the measured wrenches against the loaded soles' convex hull. It reaches
    the edge (the sole rocks on an edge in single support: the planarizer holds the roll,
    and the sagittal ZMP touches the toe or heel for a moment open loop), never beyond it
    by more than the tilt of a rocking sole moves its edge from the flat corners the
    polygon is made of (2 mm)."""
    m = metrics[mode]
    assert m.zmp_margin_m > -2e-3 and m.zmp_margin_x_m > -2e-3
    assert np.median(m.zmp_margins_m) > -1e-3  # laterally on the edge: the planarizer's
    # along x well inside most of the time (with the CoM-ZMP feedback): the sole rolls
    # onto its toe at the end of some single supports in ppd, hardly ever in ctc
    low, median = np.percentile(m.zmp_margins_x_m, [5, 50])
    assert median > 0.04
    if mode == 'ctc':
        assert low > 0.02


def test_pelvis_stays_level(metrics):
    for m in metrics.values():
        assert m.max_pitch_rad < np.radians(3.0)


def test_a_rerun_is_the_same_bit_for_bit(walks, runs):
    """ppd again, its first 3 s. The master reads the IMU and the wrenches of one task
    period before each tick (the phase reset, ctc's pitch): there at every tick, so what it
    computes does not depend on when they arrived."""
    assert all(master.ground.sensors.late == 0 for _log, master in runs.values())
    again, _ = _walk('ppd', max_steps=RERUN_STEPS)
    first = walks['ppd']
    n = len(again.t_s)
    assert n >= RERUN_STEPS - 1
    assert np.array_equal(np.array(again.pelvis), np.array(first.pelvis[:n]))
    for side in ('right', 'left'):
        assert np.array_equal(np.array(again.force[side]), np.array(first.force[side][:n]))


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_the_phase_is_reset_at_touchdown_and_the_remaining_steps_move(runs, mode):
    """Each landing the wrenches report within 60 ms of its planned touchdown moves the
    pattern's clock by half its timing error; the rest of the walk moves with it."""
    _log, master = runs[mode]
    events = master.ground.phase_reset.events
    assert len(events) >= 10
    errors = np.array([e for _t, _side, e, _d in events])
    assert np.all(np.abs(errors) <= 0.06)
    delays = np.array([d for *_rest, d in events])
    np.testing.assert_allclose(np.diff(delays), 0.5 * errors[1:], atol=1e-12)
    task = master.planner.task
    assert task.shifts[-1].after_s == pytest.approx(delays[-1])
    assert task.end_time == pytest.approx(task.table.t_s[-1] + delays[-1])
