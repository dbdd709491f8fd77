"""The compiled twins of the sim's loop state (``_simloop``) against their Python references.

Each typed state type (``loop_state``) exists twice: a Python class, the reference, and a
compiled one that the C effort gate and C step work on. Here both twins of each get the
same random and boundary sequences of operations, and after every operation each answer
and everything observable of their state must be equal; both refuse the same arrays. The
C gate and step bind to the compiled types only. (That a node holds the twins of its
process and keeps the arrays the C parts hold: test_effort_gate.py, test_nominal_step.py.)
"""
from __future__ import annotations

import random
import struct

import numpy as np
import pytest
from lower_body_msgs_py.cdr import JointEntryReader, JointStateWriter
from lower_body_sim import loop_state
from lower_body_sim.body_cache import BodyCache
from lower_body_sim.command_layout import CommandLayout, follow
from lower_body_sim.lockstep import StepBarrier
from lower_body_sim.probe import _RING, ProbeRing
from lower_body_sim.step_counter import StepCounter

C = loop_state._simloop
pytestmark = pytest.mark.skipif(C is None, reason='_simloop not built')
TABLE = ('a', 'b', 'c', 'd', 'e', 'f')


def _barrier_state(b):
    return (b.joints, b.expected, b.have, b.missing, b.answered, b.complete, b.stamp_ns,
            b.ignored, b.efforts().tobytes())


def _twin_barriers(joints):
    e = np.zeros(len(TABLE))
    return StepBarrier(joints, TABLE), C.StepBarrier(joints, TABLE, e, e.copy)


@pytest.mark.parametrize('seed', range(20))
def test_the_barrier_twins_agree_on_random_sequences(seed):
    rng = random.Random(seed)
    joints = tuple(rng.sample(TABLE, rng.randint(0, 5)))
    ref, c = _twin_barriers(joints)
    names = list(TABLE) + ['nobody', '']
    stamps = [0, 1, -1, 10**6, 2**62]
    for _ in range(300):
        op = rng.random()
        if op < 0.1:
            stamp = rng.choice(stamps)
            out = [x.open(stamp) for x in (ref, c)]
        elif op < 0.7:
            args = (rng.choice(names), rng.choice(stamps + [ref.stamp_ns] * 4),
                    rng.choice([0.0, -0.0, 1.5, -1e300, float('nan'), float('inf'), 5e-324]))
            out = [x.offer(*args) for x in (ref, c)]
        elif op < 0.85:
            joint = rng.choice(names)
            out = [x.exclude(joint) for x in (ref, c)]
        else:
            joint = rng.choice(names)
            out = [x.include(joint) for x in (ref, c)]
        assert out[0] == out[1]
        assert _barrier_state(ref) == _barrier_state(c)


def test_the_compiled_barriers_efforts_are_a_copy_of_its_array():
    e = np.zeros(len(TABLE))
    c = C.StepBarrier(('b',), TABLE, e, e.copy)
    assert c.offer('b', 0, 2.5)
    out = c.efforts()
    assert out is not e and out.tolist() == [0.0, 2.5, 0.0, 0.0, 0.0, 0.0]
    out[1] = 9.0
    assert c.efforts()[1] == 2.5
    with pytest.raises(TypeError):  # not float64: refused, never mis-written
        C.StepBarrier(('b',), TABLE, np.zeros(len(TABLE), np.float32), e.copy)
    with pytest.raises(ValueError):
        C.StepBarrier(('z',), TABLE, e, e.copy)


def _twin_probes(n_driven, dt_ns, samples):
    arrays = [np.zeros(samples, np.int64) for _ in range(4)]
    return (ProbeRing(n_driven, dt_ns, arrays[0], arrays[1]),
            C.ProbeRing(n_driven, dt_ns, arrays[2], arrays[3]))


def _probe_state(p):
    return (p.ring(), p.samples, p.first_step, p.first_wall_ns, p.last_step, p.last_wall_ns,
            p.n_driven, p.dt_ns, p.at_ns.tobytes(), p.lat_ns.tobytes())


@pytest.mark.parametrize('seed', range(20))
def test_the_probe_twins_agree_on_random_sequences(seed):
    rng = random.Random(seed)
    dt_ns = rng.choice([1, 7, 1_000_000])
    ref, c = _twin_probes(rng.randint(1, 5), dt_ns, rng.choice([1, 3, 64]))
    step = 0
    now = rng.randint(0, 10**12)
    for _ in range(400):
        now += rng.randint(0, 10**6)
        if rng.random() < 0.3:
            step = rng.choice([step + 1, step, step - 1, step + _RING, -1, -_RING - 1, 0])
            out = [p.published(step, now) for p in (ref, c)]
        else:
            k = rng.choice([step, step, step, step - 1, step + 1, step - _RING, -1, -2])
            stamp = k * dt_ns + rng.choice([0, 0, 0, dt_ns - 1, -1, 1])
            out = [p.answered(stamp, now) for p in (ref, c)]
        assert out[0] == out[1]
        assert _probe_state(ref) == _probe_state(c)
    assert len(ref.ring()[0]) == _RING


def test_a_command_stamped_before_step_0_takes_no_latency_sample():
    """A never-published slot holds step -1: a command stamped in [-dt, 0) must not count as
    its answer (that gave a sample with no publish time)."""
    for probe in _twin_probes(1, 1_000_000, 4):
        probe.published(-1, 5)
        probe.answered(-1, 10**9)
        probe.answered(-1_000_000, 10**9)
        assert probe.samples == 0 and probe.first_step == -1
        probe.published(0, 100)
        probe.answered(999_999, 350)
        assert probe.samples == 1 and (probe.at_ns[0], probe.lat_ns[0]) == (100, 250)


def test_the_probe_twins_refuse_the_same_arrays():
    for make in (ProbeRing, C.ProbeRing):
        with pytest.raises(TypeError):
            make(1, 1, np.zeros(4, np.int32), np.zeros(4, np.int32))
        with pytest.raises((TypeError, ValueError)):
            make(1, 1, np.zeros(4, np.int64), np.zeros(5, np.int64))
        with pytest.raises(ValueError):
            make(1, 0, np.zeros(4, np.int64), np.zeros(4, np.int64))


def _command(joint, t_ns, effort, names=None, n_effort=1):
    return JointStateWriter(names or [joint], 0, 0, n_effort).serialize(
        t_ns, effort=(effort,) * n_effort)


def _random_message(rng: random.Random, joint: str, t: int) -> bytes:
    """A command of ``joint``'s layout (half the time), or one of another, or noise."""
    return rng.choice([
        lambda: _command(joint, t, rng.uniform(-50, 50)),
        lambda: _command(joint, t, rng.uniform(-50, 50)),
        lambda: _command('other', t, 1.0),
        lambda: _command(joint, t, 1.0, names=[joint, 'x'], n_effort=2),
        lambda: _command(joint, t, 1.0, n_effort=0),
        lambda: _command(joint, t, 1.0)[:-1],
        lambda: _command(joint, t, 1.0) + b'\0\0\0\0',
        lambda: bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 60))),
    ])()


@pytest.mark.parametrize('seed', range(10))
def test_the_layout_twins_agree_following_a_reader(seed):
    """Both twins follow one reader through random messages: the same layout learnt or
    forgotten, the same offset found (or not) in every message."""
    rng = random.Random(seed)
    joint = 'right_knee_pitch'
    reader, ref, c = JointEntryReader(joint), CommandLayout(), C.CommandLayout()
    found = 0
    for _ in range(200):
        t = rng.choice([0, 1, 10**9 - 1, 10**9, 2**31 * 10**9 - 1])
        raw = _random_message(rng, joint, t)
        assert ref.effort_at(raw) == c.effort_at(raw)
        if rng.random() < 0.5:
            try:
                reader.read(raw)
            except Exception:  # malformed: the reader keeps or drops what it knew
                pass
            for layout in (ref, c):
                follow(layout, reader, joint)
        assert (ref.length, ref.segments) == (c.length, c.segments)
        assert ref.effort_at(raw) == c.effort_at(raw)
        found += c.effort_at(raw) >= 0
    assert found > 20  # the layout was known and found, often
    assert c.effort_at(b'') == -1 and c.effort_at('not bytes') == -1


def test_the_layout_twins_agree_on_boundary_layouts():
    good = ((0, 4, b'\0\1\0\0'), (12, 20, b'abcdefgh'))
    for args in [(28, good, 20), (28, good, 12), (28, good, 11), (28, good, 21), (11, (), 12),
                 (28, ((-1, 3, b'abc'),), 20), (28, ((26, 29, b'abc'),), 20),
                 (28, ((25, 28, b'abc'),), 20), (28, (), 20)]:
        ref, c = CommandLayout(), C.CommandLayout()
        assert ref.learn(*args) == c.learn(*args), args
        assert (ref.length, ref.segments) == (c.length, c.segments)
        for raw in (b'\0\1\0\0' + bytes(8) + b'abcdefgh' + bytes(8), bytes(28), bytes(29)):
            assert ref.effort_at(raw) == c.effort_at(raw)
    for layout in (CommandLayout(), C.CommandLayout()):
        with pytest.raises(TypeError):
            layout.learn(28, ((0, 4, 'text'),), 20)


def test_the_counter_twins_agree():
    ref, c = StepCounter(3), C.StepCounter(3)
    for k in range(100):
        if k % 17 == 5:
            ref.step = c.step = k * 11
        ref.advance(), c.advance()
        assert (ref.step, ref.stamp_ns, ref.dt_ns) == (c.step, c.stamp_ns, c.dt_ns)
    for make in (StepCounter, C.StepCounter):
        with pytest.raises(ValueError):
            make(0)


def _cache_arrays(n, d):
    m = len(d)
    return (np.zeros(n), np.zeros(n), np.array(d, np.int64), np.zeros((m, m)), np.zeros(m))


def test_the_cache_twins_agree_on_random_sequences():
    rng = random.Random(3)
    ref, c = BodyCache(*_cache_arrays(10, [1, 3, 4])), C.BodyCache(*_cache_arrays(10, [1, 3, 4]))
    for k in range(300):
        op = rng.random()
        for x in (ref, c):
            if op < 0.3:
                x.fresh = op < 0.15
            elif op < 0.6:
                x.ready = op < 0.45
            elif op < 0.9:
                x.forget()
            elif k > 250:
                x.retire()
        assert (ref.fresh, ref.ready, ref.retired) == (c.fresh, c.ready, c.retired)
    for x in (ref, c):  # a retired cache is never current again
        x.fresh = x.ready = True
        assert x.retired and not x.fresh and not x.ready


@pytest.mark.parametrize('bad', [
    lambda: (np.zeros(10), np.zeros(9), np.zeros(2, np.int64), np.zeros((2, 2)), np.zeros(2)),
    lambda: (np.zeros(10), np.zeros(10), np.array([0, 10]), np.zeros((2, 2)), np.zeros(2)),
    lambda: (np.zeros(10), np.zeros(10), np.array([0, -1]), np.zeros((2, 2)), np.zeros(2)),
    lambda: (np.zeros(10), np.zeros(10), np.array([0, 1]), np.zeros((2, 3)), np.zeros(2)),
    lambda: (np.zeros(10), np.zeros(10), np.array([0, 1]), np.zeros((2, 2)).T[:, :],
             np.zeros(3)),
    lambda: (np.zeros(10, np.float32), np.zeros(10), np.array([0]), np.zeros((1, 1)),
             np.zeros(1)),
    lambda: (np.zeros(10), np.zeros(10), np.array([0, 1]), np.zeros((4, 4))[::2, ::2],
             np.zeros(2)),
])
def test_the_cache_twins_refuse_the_same_arrays(bad):
    for make in (BodyCache, C.BodyCache):
        with pytest.raises(TypeError):
            make(*bad())


def test_the_cache_twins_hand_out_the_arrays_they_were_given():
    arrays = _cache_arrays(10, [2, 5])
    for x in (BodyCache(*arrays), C.BodyCache(*arrays)):
        assert all(a is b for a, b in zip((x.q, x.v, x.d_idx, x.k, x.c), arrays))


def test_the_writer_template_is_what_the_c_step_is_handed():
    """The C step lays out /joint_states from the writer's template and offsets: packing
    into them must give the writer's own bytes."""
    w = JointStateWriter(TABLE, 6, 6, 6)
    q, v, e = (np.arange(6) * s for s in (0.1, -0.2, 3.0))
    raw = bytearray(w._template)
    raw[w._stamp_at:w._stamp_at + 8] = struct.pack('<iI', 12, 345)
    for at, x in zip(w.value_offsets, (q, v, e)):
        raw[at:at + 48] = struct.pack('<6d', *x)
    assert bytes(raw) == w.serialize(12 * 10**9 + 345, q, v, e)


def test_the_c_gate_and_step_bind_to_the_compiled_state_types_only():
    from lower_body_sim import effort_gate, nominal_step
    right = loop_state.types()
    for module in (effort_gate._effortgate, nominal_step._nominalstep):
        for wrong in (right[1:] + right[:1], (StepBarrier,) + right[1:], (1, 2, 3, 4, 5)):
            with pytest.raises(TypeError):
                module.bind(*wrong)
        module.bind(*right)  # a failed bind kept the types bound before
