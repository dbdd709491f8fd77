"""The sim's nominal step in C (``_nominalstep.c``) against its reference, the Python step.

Two sims drive the same joints and take the same effort commands: one steps through the C
``NominalStep``, one in Python only. After every step both must be in the same state, to
the bit: the step, the applied torques, the true and cached readings, the prepared shaping
terms, the brakes' anchors, the barrier, the probe's rings, the re-send schedule; and every
message either published (``/joint_states``, its task-rate copy, ``/clock``) must be the
same bytes. The steps cover the nominal case (commands within and far beyond the peak
torques, the task-rate and /clock steps) and the cases the C step hands to Python (a
slave lost and back, so a brake; the run's last step; sensor noise; a non-finite command),
in lockstep and real time; the C step must have taken most steps, or the test says
nothing.
"""
from __future__ import annotations

import random

import numpy as np
import pytest
import rclpy
from lower_body_msgs_py.cdr import JointStateWriter
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import leg_joints
from lower_body_sim import nominal_step
from lower_body_sim.node import SimNode
from rclpy.parameter import Parameter

pytestmark = [pytest.mark.dds,
              pytest.mark.skipif(not nominal_step.available(), reason='C step not built')]
DRIVEN = list(leg_joints('right'))
_WRITERS = {j: JointStateWriter([j], 0, 0, 1) for j in DRIVEN}  # a slave's layout


class _Recorder:
    """Stands in for a publisher: keeps what is published."""

    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg if isinstance(msg, bytes) else (msg.clock.sec, msg.clock.nanosec))


@pytest.fixture
def twins():
    """twins(clock_mode, **parameters) -> (a sim with the C step, one without)."""
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []

    def make(clock_mode: str, **extra):
        def sim(name):
            node = SimNode(name, context=context, parameter_overrides=[
                Parameter('joints', value=DRIVEN), Parameter('clock_mode', value=clock_mode),
                Parameter('task_state_period_steps', value=5),
                Parameter('clock_period_steps', value=10)]
                + [Parameter(k, value=v) for k, v in extra.items()])
            node.sent = []
            node._publish_states = node.sent.append  # every /joint_states, in order
            node.pub_task_states, node.pub_clock = _Recorder(), _Recorder()
            node._nominal_step = nominal_step.make_nominal_step(node)  # handed the above
            nodes.append(node)
            return node
        with_c, reference = sim('c_step_sim'), sim('python_step_sim')
        reference._nominal_step = None
        assert with_c._nominal_step is not None
        return with_c, reference

    yield make
    for node in nodes:
        node.destroy_node()
    context.try_shutdown()


def _state_of(sim: SimNode):
    ph, b, p, r = sim.physics, sim.barrier, sim.probe, sim.resend
    q, v = ph.read()
    affine = (ph.cache.k.tobytes(), ph.cache.c.tobytes()) if ph.cache.ready else ()
    step_of, _, answers = p.ring.ring()
    return (sim.step, np.asarray(sim.applied).tobytes(), sim._true_q.tobytes(),
            sim._true_v.tobytes(), q.tobytes(), v.tobytes(), ph.cache.fresh, affine,
            sim._brake_at.tobytes(), sim.braked.tobytes(), b.stamp_ns, sorted(b.have),
            sorted(b.expected), b.efforts().tobytes(), step_of, answers,
            p.first_step, p.last_step, p.samples, r._interval, r.resent, sim.sent,
            sim.pub_task_states.sent, sim.pub_clock.sent)


def _answer_step(sims, rng: random.Random, scale: float) -> None:
    t = sims[0].stamp_ns
    for joint in rng.sample(DRIVEN, len(DRIVEN)):
        raw = _WRITERS[joint].serialize(t, effort=(rng.uniform(-scale, scale),))
        for sim in sims:
            sim._command_callbacks[joint](raw)


def test_lockstep_steps_leave_both_sims_in_the_same_state(twins):
    with_c, reference = twins('lockstep')
    sims = (with_c, reference)
    rng = random.Random(4)
    steps = 300
    lost = None
    for k in range(steps):
        if k % 50 in (20, 25):  # a slave lost for five steps (a brake: Python's), then back
            what = 'lost' if k % 50 == 20 else 'back'
            joint = lost = rng.choice(DRIVEN) if what == 'lost' else lost
            for sim in sims:
                sim.lost.discard(joint) if what == 'back' else sim.lost.add(joint)
                sim._apply(joint, what)
            assert _state_of(with_c) == _state_of(reference)
        t = with_c.stamp_ns
        _answer_step(sims, rng, 400.0 if k % 7 == 0 else 40.0)  # some far beyond the peak
        assert with_c.stamp_ns == t + with_c.dt_ns  # (with a joint lost, maybe sooner)
        assert _state_of(with_c) == _state_of(reference)
    taken, declined = with_c._nominal_step.steps, with_c._nominal_step.declined
    assert taken > 0.6 * steps, (taken, declined)
    assert declined > 0  # the braked steps at least
    assert len(with_c.pub_task_states.sent) >= steps // 5 - 1
    assert len(with_c.pub_clock.sent) >= steps // 10 - 1
    assert with_c.probe.samples == reference.probe.samples > 0.9 * steps


def test_the_last_step_and_noise_are_pythons_and_identical(twins):
    with_c, reference = twins('lockstep', max_steps=30, position_noise_rad=1e-4,
                              velocity_noise_rad_s=1e-3)
    rng = random.Random(5)
    for _ in range(29):
        _answer_step((with_c, reference), rng, 40.0)
        assert _state_of(with_c) == _state_of(reference)
    assert with_c._nominal_step.steps == 0  # noise: every step in Python


def test_the_last_step_of_a_quiet_run_is_pythons(twins):
    with_c, reference = twins('lockstep', max_steps=12)
    rng = random.Random(6)
    for _ in range(12):
        _answer_step((with_c, reference), rng, 40.0)
        assert _state_of(with_c) == _state_of(reference)
    assert with_c.step == 12 and with_c._done
    assert with_c._nominal_step.steps == 10  # the first (unprepared) and the last: Python


def test_real_time_steps_leave_both_sims_in_the_same_state(twins):
    with_c, reference = twins('realtime')
    sims = (with_c, reference)
    for sim in sims:
        sim._started = True
    rng = random.Random(8)
    for k in range(200):
        t = with_c.stamp_ns
        for joint in DRIVEN:
            if rng.random() < 0.1 or (joint == DRIVEN[0] and 50 <= k < 180):
                continue  # late (the newest command applies), or silent: after
                # command_timeout_s (100 steps) braked, a step for Python
            raw = _WRITERS[joint].serialize(t, effort=(rng.uniform(-40.0, 40.0),))
            for sim in sims:
                sim._command_callbacks[joint](raw)
        for sim in sims:
            sim._on_realtime_tick()
        assert _state_of(with_c) == _state_of(reference)
    assert with_c._nominal_step.steps > 100 and with_c._nominal_step.declined >= 25


def test_a_non_finite_command_is_rejected_by_python_and_changes_nothing(twins):
    with_c, _ = twins('lockstep')
    _answer_step((with_c,), random.Random(9), 1.0)  # step 0 prepares the shaping
    before = _state_of(with_c)
    efforts = np.zeros(len(with_c.applied))
    efforts[3] = np.nan
    with pytest.raises(InvalidInputError):
        with_c._advance(efforts)
    assert _state_of(with_c)[:9] == before[:9]  # the step, torques, readings: untouched


def test_the_c_step_works_on_the_arrays_the_node_keeps(twins):
    """The C step holds the node's, physics' and sensor's arrays from its construction:
    after a run with brakes and C steps, every one is still the object the node reads."""
    with_c, reference = twins('lockstep')
    ph = with_c.physics
    held = {name: getattr(with_c, name) for name in
            ('applied', 'braked', '_brake_at', '_true_q', '_true_v', '_latest',
             '_latest_stamp')}
    cache = (ph.cache, ph.cache.q, ph.cache.v, ph.cache.k, ph.cache.c)
    rng = random.Random(10)
    for k in range(40):
        if k in (10, 15):
            joint = DRIVEN[1]
            for sim in (with_c, reference):
                sim.lost.discard(joint) if k == 15 else sim.lost.add(joint)
                sim._apply(joint, 'back' if k == 15 else 'lost')
        _answer_step((with_c, reference), rng, 40.0)
        assert _state_of(with_c) == _state_of(reference)
    assert with_c._nominal_step.steps > 20
    assert all(getattr(with_c, name) is a for name, a in held.items())
    assert (ph.cache, ph.cache.q, ph.cache.v, ph.cache.k, ph.cache.c) == cache


def test_a_retired_cache_sends_every_step_to_python(twins):
    """The driven joints changed under a built C step (its cache retired): it declines, and
    Python steps, identically."""
    with_c, reference = twins('lockstep')
    rng = random.Random(11)
    _answer_step((with_c, reference), rng, 40.0)
    for sim in (with_c, reference):
        sim.physics.hold_passive([DRIVEN[0]])
    taken = with_c._nominal_step.steps
    for _ in range(5):
        _answer_step((with_c, reference), rng, 40.0)
        assert _state_of(with_c) == _state_of(reference)
    assert with_c._nominal_step.steps == taken and with_c._nominal_step.declined >= 5
