"""A flexible-joint run through the launcher is the in-process run, bit for bit.

The resonance and gear-ratio demos run every case as the multi-process stack and read the
link side from the recording (``/lower_body/link_states``); their tests run in one process
for the speed. Both are the same lockstep run: the sim (``links: flexible``), the master,
five slaves and the recorder on the paper's experiment compressed to 0.4 s and a 0.1-s
hold, recorded once each way and compared message by message on the joint states and the
link states.
"""
from __future__ import annotations

import numpy as np
import pytest
from lower_body_bringup import flex_study as fs
from lower_body_bringup.flex_recording import read_states, read_study
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py import topics

pytestmark = pytest.mark.dds
DURATION_S, SETTLE_S = 0.4, 0.1
STEPS = round((DURATION_S + SETTLE_S) / 1e-3)  # the run's steps up to the master's end


def _spec(path) -> StackSpec:
    return StackSpec(duration_s=DURATION_S, settle_s=SETTLE_S, record=str(path),
                     extra={'sim': {'links': 'flexible'}})


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('flex_stack')
    run_inprocess(_spec(tmp / 'inprocess.mcap'), timeout_s=300)
    code, errors = fs.launch(_spec(tmp / 'launcher.mcap'), timeout_s=300)
    return tmp, code, errors


@pytest.mark.parametrize('topic', [topics.JOINT_STATES, topics.LINK_STATES])
def test_the_launchers_flexible_run_records_what_the_in_process_run_does(runs, topic):
    tmp, code, errors = runs
    assert code == 0, errors[-30:]
    a = read_states(tmp / 'inprocess.mcap', topic)
    b = read_states(tmp / 'launcher.mcap', topic)
    for states in (a, b):  # every step from the first, whichever way the stack ran
        assert states.stamp_ns[0] == 0
        assert np.all(np.diff(states.stamp_ns) == 1_000_000)
    n = min(len(a.stamp_ns), len(b.stamp_ns))
    assert n >= STEPS - 5, (len(a.stamp_ns), len(b.stamp_ns))
    assert a.names == b.names
    for field in ('stamp_ns', 'position', 'velocity', 'effort'):
        x, y = getattr(a, field)[:n], getattr(b, field)[:n]
        assert np.array_equal(x, y), (field, np.flatnonzero(np.any(x != y, axis=-1))[:3]
                                      if x.ndim > 1 else None)


def test_the_link_side_is_not_the_motor_side(runs):
    """The spring deflects under the legs' weight: the recorded link states are the link's,
    not a copy of the encoders'."""
    tmp, _code, _errors = runs
    k, c = fs.springs(0.02)
    s = read_study(tmp / 'launcher.mcap', StackSpec().joints, True, k, c)
    deflection = np.abs(s.motor_rad - s.link_rad)
    assert np.all(deflection.max(axis=0) > 1e-5)
    # the motor angle from the spring's law is the encoder's, to within its quantisation
    assert np.max(np.abs(s.motor_rad - s.encoder_rad)) < 1e-5
