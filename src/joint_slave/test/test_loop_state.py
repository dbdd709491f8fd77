"""The compiled loop state (``_fasttick.LoopState``, ``_fasttick.SetpointBuffer``) against
its reference, the pure-Python ``LoopState`` and ``SetpointBuffer``: the same operations
leave both in the same state, and the compiled one holds what Python stores in it."""
from __future__ import annotations

import math
import random

import pytest
from joint_slave import fast_tick
from joint_slave.loop_state import LoopState
from joint_slave.setpoints import KEEP, SetpointBuffer
from lower_body_control.servo import JointServo, ServoFlags, ServoMode, servo_config
from lower_body_msgs_py.values import JointReading, Setpoint

pytestmark = pytest.mark.skipif(fast_tick._fasttick is None, reason='C tick not built')
MS = 1_000_000


def _twins(lockstep: bool = True):
    return (fast_tick.make_loop_state(lockstep, 12.5, compiled=True),
            fast_tick.make_loop_state(lockstep, 12.5, compiled=False))


def _fields(state) -> tuple:
    return tuple(getattr(state, name) for name in ServoFlags.__slots__ + LoopState.__slots__
                 if name != 'setpoints')


def test_a_new_loop_state_is_the_reference_s():
    for lockstep in (True, False):
        compiled, reference = _twins(lockstep)
        assert isinstance(reference, LoopState)
        assert isinstance(reference.setpoints, SetpointBuffer)
        assert repr(_fields(compiled)) == repr(_fields(reference))
        assert compiled.setpoints.keep == reference.setpoints.keep == KEEP


def test_every_field_keeps_what_is_stored_in_it():
    compiled, _ = _twins()
    values = {'energised': False, 'latched': True, 'latch_reason': 'sensor data lost',
              'hold_position': 0.25, 'brake_position': -1.5, 'last_stamp': 2**62,
              'last_command': b'\x00\x01cdr', 'sensor_lost': True, 'master_lost': True,
              'state_readers': 3, 'woken_by_setpoints': False, 'waiting_since': 7.75,
              'last_reading_wall': 1e9 + 0.125, 'ticks': 10**12, 'saturated_ticks': 17,
              'tick_in_c': True}
    for name, value in values.items():
        setattr(compiled, name, value)
        assert getattr(compiled, name) == value, name
    for name in ('hold_position', 'brake_position', 'last_command', 'waiting_since'):
        setattr(compiled, name, None)
        assert getattr(compiled, name) is None
    with pytest.raises(AttributeError):
        compiled.lockstep = False  # the clock mode is the node's for its life
    with pytest.raises(AttributeError):
        compiled.setpoints = SetpointBuffer()
    with pytest.raises(AttributeError):
        compiled.anything_else = 1


def _setpoint(rng: random.Random, newest: int) -> Setpoint:
    stamp = max(0, newest + rng.choice([-20, -5, -1, 0, 0, 1, 5, 5, 5, 40]) * MS)
    return Setpoint(stamp, rng.uniform(-1, 1), rng.uniform(-2, 2), rng.uniform(-50, 50),
                    rng.uniform(-20, 20), rng.choice([5, 5, 5, 1, 50]) * MS)


@pytest.mark.parametrize('seed', range(4))
def test_the_compiled_set_point_buffer_files_as_the_reference_does(seed):
    rng = random.Random(seed)
    compiled, reference = (state.setpoints for state in _twins())
    newest, last_tick = 0, -1
    for _ in range(3000):
        r = rng.random()
        if r < 0.5:
            sp = _setpoint(rng, newest)
            if rng.random() < 0.1 and reference.items:
                sp = rng.choice(reference.items)  # a re-send
            newest = max(newest, sp.stamp_ns)
            assert compiled.is_stale(sp, last_tick) == reference.is_stale(sp, last_tick)
            assert compiled.offer(sp, last_tick) == reference.offer(sp, last_tick)
        elif r < 0.8:
            t = newest + rng.choice([-30, -3, 0, 2, 9]) * MS
            assert compiled.at(t) is reference.at(t)  # the same Setpoint object
            last_tick = max(last_tick, t)
        else:
            last_tick += rng.choice([1, 5, 50]) * MS
        assert compiled.items == reference.items
        assert all(a is b for a, b in zip(compiled.items, reference.items))
        assert len(compiled) == len(reference) and bool(compiled) == bool(reference.items)


def test_set_point_stamps_at_the_ends_of_int64():
    compiled, reference = (state.setpoints for state in _twins())
    late = Setpoint(2**63 - 10, 0.0, valid_for_ns=2**62)  # expires past int64: saturated
    early = Setpoint(-(2**63) + 1, 0.0, valid_for_ns=-(2**62))
    for sp in (late, early):
        for buffer in (compiled, reference):
            buffer.offer(sp, 0)
    assert compiled.items == reference.items
    for t in (0, 2**63 - 1, -(2**63)):
        assert compiled.at(t) is reference.at(t)
    probe = Setpoint(0, 0.0, valid_for_ns=5 * MS)
    assert compiled.is_stale(probe, 2**62) == reference.is_stale(probe, 2**62)


def test_the_servo_runs_the_same_on_either_state():
    """The servo's flags in the compiled state: its modes, holds and brakes the same."""
    config = servo_config('right_knee_pitch')
    compiled, reference = _twins(False)
    servos = [JointServo(config, flags=state) for state in (compiled, reference)]
    rng = random.Random(7)
    sp = Setpoint(0, 0.1, 0.0, 0.0, 0.0, 5 * MS)
    modes = set()
    for k in range(2000):
        t = k * MS
        if rng.random() < 0.2:
            sp = Setpoint(t, rng.uniform(-0.5, 0.5), rng.uniform(-1, 1), 0.0, 0.0, 5 * MS)
        q = rng.choice([rng.uniform(-1, 1), math.nan]) if rng.random() < 0.01 else \
            rng.uniform(-1, 1)
        v = rng.uniform(-3, 3) if rng.random() < 0.95 else rng.uniform(10, 40)
        given = None if rng.random() < 0.05 else sp
        reading = JointReading(t if rng.random() < 0.9 else t + 400 * MS, q, v, 0.0)
        outs = [servo.update(reading, given) for servo in servos]
        assert repr(outs[0]) == repr(outs[1]), f'tick {k}'
        modes.add(outs[0].mode)
        assert repr(_fields(compiled)) == repr(_fields(reference)), f'tick {k}'
        if rng.random() < 0.01:
            for servo in servos:
                servo.brake('test')
        if rng.random() < 0.005:
            for servo in servos:
                servo.energised = False  # the lifecycle deactivated
        if rng.random() < 0.02:
            for servo in servos:
                servo.enable()
    assert modes == set(ServoMode), modes  # every mode was gone through
