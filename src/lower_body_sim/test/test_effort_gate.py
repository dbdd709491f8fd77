"""The sim's C effort gate (``_effortgate.c``) against its reference, the Python callback.

Two sims drive the same joints and take the same effort-command messages: one through the
C gate, one through ``SimNode._on_command_raw`` only. After every message both must be in
the same state, to the bit: the step, the barrier (open stamp, who answered, who is
expected, the efforts, the ignored count), the latency probe's counts, the newest commands
and their stamps, the rejected count, the re-send schedule, the brakes, the physics state
and the applied torques. The messages cover the nominal answer, the one that completes the
step (and the probe's latency sample) and every case the gate hands to Python (duplicates,
older and newer steps, a joint lost and back, other layouts, a command for another joint,
two efforts, non-finite efforts, negative stamps, truncated bytes), in lockstep and real
time; the gate must have taken a good share of the answers, or the test says nothing.
"""
from __future__ import annotations

import math
import random
import time

import numpy as np
import pytest
import rclpy
from lower_body_msgs_py.cdr import JointStateWriter
from lower_body_msgs_py.joints import leg_joints
from lower_body_runtime import acceleration
from lower_body_sim import effort_gate, loop_state
from lower_body_sim.body_cache import BodyCache
from lower_body_sim.lockstep import StepBarrier
from lower_body_sim.node import SimNode
from lower_body_sim.probe import ProbeRing
from lower_body_sim.step_counter import StepCounter
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

pytestmark = [pytest.mark.dds,
              pytest.mark.skipif(effort_gate._effortgate is None, reason='C gate not built')]
_simloop = loop_state._simloop
DRIVEN = list(leg_joints('right'))
STEP_NS = 1_000_000
_WRITERS = {j: JointStateWriter([j], 0, 0, 1) for j in DRIVEN}  # a slave's layout


@pytest.fixture
def twins(monkeypatch):
    """twins(clock_mode) -> (a sim with the gate, one without); destroyed afterwards (a
    node left to the garbage collector stays on the graph: test_cli counted these)."""
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []

    def make(clock_mode: str):
        def sim(name):
            node = SimNode(name, context=context, parameter_overrides=[
                Parameter('joints', value=DRIVEN), Parameter('clock_mode', value=clock_mode)])
            nodes.append(node)
            return node
        gated = sim('gated_sim')
        monkeypatch.setenv(acceleration.ENV, 'python')
        reference = sim('reference_sim')
        monkeypatch.delenv(acceleration.ENV)
        # The drive-train kernel equals numpy's only to rounding (test_physics): both sims
        # get the same one, so that what is compared is the gate.
        reference.physics._c = gated.physics._c
        assert all(map(effort_gate.in_c, gated._command_callbacks.values()))
        assert not any(map(effort_gate.in_c, reference._command_callbacks.values()))
        # each on its process's twins of the loop state: compiled, and the Python ones
        assert effort_gate.in_c_state(gated) and type(gated.physics.cache) is _simloop.BodyCache
        assert (type(reference.barrier), type(reference.probe.ring), type(reference.counter),
                type(reference.physics.cache)) == (StepBarrier, ProbeRing, StepCounter,
                                                   BodyCache)
        return gated, reference

    yield make
    for node in nodes:
        node.destroy_node()
    context.try_shutdown()


def _command(joint: str, t_ns: int, effort: float) -> bytes:
    return _WRITERS[joint].serialize(t_ns, effort=(effort,))


def _message(joint: str, **fields) -> bytes:
    t_ns = fields.pop('t_ns')
    msg = JointState(**fields)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return serialize_message(msg)


def _odd(rng: random.Random, joint: str, t_ns: int) -> bytes:
    """A message on ``joint``'s topic that is not its slave's nominal answer."""
    other = rng.choice([j for j in DRIVEN if j != joint])
    e = rng.uniform(-30.0, 30.0)
    return rng.choice([
        lambda: _command(joint, t_ns, rng.choice([math.nan, math.inf, -math.inf])),
        lambda: _command(joint, t_ns - STEP_NS, e),                 # an older step
        lambda: _command(joint, t_ns + STEP_NS, e),                 # a step not open yet
        lambda: _command(joint, -STEP_NS, e),                       # a negative stamp
        lambda: _command(other, t_ns, e),                           # another joint's
        lambda: _command(joint, t_ns, e)[:-3],                      # truncated
        lambda: _message(joint, t_ns=t_ns, name=[joint], position=[0.1], effort=[e]),
        lambda: _message(joint, t_ns=t_ns, name=[joint, other], effort=[e, e]),
        lambda: _message(joint, t_ns=t_ns, name=[joint], effort=[]),
    ])()


def _state_of(sim: SimNode):
    b, p, r = sim.barrier, sim.probe, sim.resend
    q, v = sim.physics.read()
    step_of, _, answers = p.ring.ring()
    return (sim.step, b.stamp_ns, sorted(b.have), sorted(b.expected), b.efforts().tobytes(),
            b.ignored, step_of, answers, p.samples, sim._latest.tobytes(),
            sim._latest_stamp.tobytes(), sim.rejected, r._interval, r.resent,
            sim.deadline_misses, sim.braked.tobytes(), q.tobytes(), v.tobytes(),
            np.asarray(sim.applied).tobytes())


def _feed(sims, joint: str, raw: bytes) -> None:
    for sim in sims:
        sim._command_callbacks[joint](raw)
    assert _state_of(sims[0]) == _state_of(sims[1])


def _taken(sim: SimNode) -> int:
    return sum(cb.taken for cb in sim._command_callbacks.values())


def test_lockstep_answers_leave_both_sims_in_the_same_state(twins):
    gated, reference = twins('lockstep')
    sims = (gated, reference)
    began_ns = time.monotonic_ns()
    rng = random.Random(6)
    steps = 300
    for _ in range(steps):
        t = gated.stamp_ns
        assert reference.stamp_ns == t
        if rng.random() < 0.04:  # a slave lost, or back (the barrier's expected set)
            joint = rng.choice(DRIVEN)
            what = 'back' if joint in gated.lost or rng.random() < 0.3 else 'lost'
            for sim in sims:
                sim.lost.discard(joint) if what == 'back' else sim.lost.add(joint)
                sim._apply(joint, what)
            assert _state_of(gated) == _state_of(reference)
            if gated.stamp_ns != t:
                continue
        for joint in rng.sample(DRIVEN, len(DRIVEN)):
            if rng.random() < 0.08:
                _feed(sims, joint, _odd(rng, joint, t))
            _feed(sims, joint, _command(joint, t, rng.uniform(-40.0, 40.0)))
            if rng.random() < 0.05:  # a re-sent step answered again
                _feed(sims, joint, _command(joint, t, rng.uniform(-40.0, 40.0)))
            if gated.stamp_ns != t:
                break
        for joint in gated.barrier.missing:  # answers lost to odd messages above
            _feed(sims, joint, _command(joint, t, 0.5))
        assert gated.stamp_ns == t + STEP_NS
    fallbacks = sum(cb.fallbacks for cb in gated._command_callbacks.values())
    stepped = sum(cb.stepped for cb in gated._command_callbacks.values())
    assert _taken(gated) > 4 * steps, (_taken(gated), fallbacks)  # ~5 answers per step
    assert stepped > 0.9 * steps  # the completing answers too (a lost slave's exclusion
    assert fallbacks > 0.1 * steps  # steps in Python); the odd messages are Python's
    assert gated.rejected > 0 and gated.barrier.ignored > 0
    assert gated.probe.samples == reference.probe.samples > 0.9 * steps
    p = gated.probe  # the latency samples the gate took: a publish time, a short latency
    newest = np.arange(p.samples) % len(p._lat_ns)
    assert set(p._at_ns[newest[-50:]]) <= set(p.ring.ring()[1])
    within_ns = time.monotonic_ns() - began_ns  # a latency, not a stamp: inside the test
    assert (p._lat_ns[newest] > 0).all() and (p._lat_ns[newest] <= within_ns).all()


def test_real_time_answers_leave_both_sims_in_the_same_state(twins):
    gated, reference = twins('realtime')
    sims = (gated, reference)
    rng = random.Random(7)
    steps = 300
    for _ in range(steps):
        t = gated.stamp_ns
        for joint in rng.sample(DRIVEN, len(DRIVEN)):
            r = rng.random()
            if r < 0.08:
                _feed(sims, joint, _odd(rng, joint, t))
            elif r < 0.12:
                continue  # late: a deadline miss
            _feed(sims, joint, _command(joint, t - (STEP_NS if r < 0.2 else 0),
                                        rng.uniform(-40.0, 40.0)))
        for sim in sims:
            sim._on_realtime_tick()
        assert _state_of(gated) == _state_of(reference)
    assert _taken(gated) > 2.5 * steps
    assert gated.deadline_misses > 0


@pytest.mark.parametrize('clock_mode', ['realtime', 'lockstep'])
def test_a_command_stamped_after_the_current_step_is_rejected_not_applied(twins, clock_mode):
    """No slave answers a step before the sim publishes it: such a command (a foreign or
    broken writer's) is counted and ignored by both paths; the slave's next answer is the
    joint's command."""
    for sim in twins(clock_mode):
        joint, i = DRIVEN[0], sim._index[DRIVEN[0]]
        t = sim.stamp_ns
        sim._command_callbacks[joint](_command(joint, t, 1.0))
        rejected = sim.rejected
        for stamp in (t + STEP_NS, (2**31 - 1) * 10**9):
            sim._command_callbacks[joint](_command(joint, stamp, 1e6))
        assert sim.rejected == rejected + 2
        assert sim._latest[i] == 1.0 and sim._latest_stamp[i] == t


def test_an_answer_taken_in_c_pushes_the_re_send_back(twins):
    """ResendBackoff.progressed, at the answer's time."""
    gated, _ = twins('lockstep')
    joint = DRIVEN[0]
    gated._command_callbacks[joint](_command(joint, gated.stamp_ns, 1.0))  # learns the layout
    gated._advance(np.zeros(len(gated.applied)))  # the next step, nothing answered yet
    time.sleep(0.02)
    before = gated._command_callbacks[joint].taken
    t0 = time.monotonic()
    gated._command_callbacks[joint](_command(joint, gated.stamp_ns, 1.0))
    t1 = time.monotonic()
    assert gated._command_callbacks[joint].taken == before + 1
    assert t0 <= gated.resend._last_s <= t1
    assert gated.resend._due_s >= gated.resend._last_s + gated.resend.first_s


def test_the_gate_holds_the_nodes_arrays_and_refuses_others(twins):
    """The gate writes the newest-command arrays in place, held from its construction: the
    node never rebinds them (its answers land in the arrays the node reads), and arrays it
    was not written for (here int32 stamps) are refused when it is built, not mis-written."""
    gated, reference = twins('lockstep')
    latest, stamps = gated._latest, gated._latest_stamp
    sims = (gated, reference)
    for _ in range(3):
        t = gated.stamp_ns
        for joint in DRIVEN:
            _feed(sims, joint, _command(joint, t, 1.0))
    assert _taken(gated) > 0
    assert gated._latest is latest and gated._latest_stamp is stamps
    assert stamps[gated._index[DRIVEN[0]]] == gated.stamp_ns - STEP_NS
    for bad in (stamps.astype(np.int32), np.zeros((2, len(stamps)), np.int64)):
        with pytest.raises(TypeError):
            effort_gate._EffortGate(gated.command_layouts[DRIVEN[0]], 0, lambda raw: None,
                                    latest, bad, gated.probe.ring, gated.barrier,
                                    gated._advance_barrier, gated.resend.progressed)
