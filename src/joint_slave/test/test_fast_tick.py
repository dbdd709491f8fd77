"""The slave's C tick (``_fasttick.c``) against its reference, the Python tick.

Two slaves of the same joint take the same messages: one through the C callback, with
the compiled loop state, one on the pure-Python path (``LoopState``, ``SetpointBuffer``,
``SlaveLoop.on_joint_states_raw``). After every message both must be in the same
state, to the bit: the effort command's bytes, the servo output, the reading, the stamp,
the tick and saturation counts. The inputs cover the nominal tick and every case the C
tick hands to Python (re-sent and older steps, due and stale set-points, limits, over-speed,
saturation, absurd and non-finite readings, another layout), in ppd and ctc, lockstep and
real time; the C tick must have taken a good share of the ticks, or the test says nothing.
In the receive thread the set-points are filed in C too: the raw set-points then cover
what it files and every case it hands to Python (re-sent, stale, non-finite, zero
validity, another joint's).
"""
from __future__ import annotations

import math
import random
import time

import pytest
import rclpy
import rclpy.executors
from joint_slave import fast_tick
from joint_slave.loop_state import LoopState
from joint_slave.node import SlaveNode
from lower_body_msgs_py.cdr import SetpointWriter
from lower_body_msgs_py.conversions import setpoint_msg
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_msgs_py.values import Setpoint
from lower_body_runtime import acceleration
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

pytestmark = [pytest.mark.dds,
              pytest.mark.skipif(fast_tick._fasttick is None, reason='C tick not built')]
JOINT = 'right_knee_pitch'
STEP_NS = 1_000_000


def _twins(context, mode: str, clock_mode: str):
    """A slave on the compiled path and one on the pure-Python path (the reference)."""
    def slave():
        return SlaveNode(context=context, parameter_overrides=[
            Parameter('joint', value=JOINT), Parameter('mode', value=mode),
            Parameter('clock_mode', value=clock_mode)])
    fast = slave()
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(acceleration.ENV, 'python')
        reference = slave()
    assert isinstance(fast._tick_callback, fast_tick._fasttick.FastTick)
    assert isinstance(fast.loop.state, fast_tick._fasttick.LoopState)
    assert isinstance(reference.loop.state, LoopState)
    assert reference._tick_callback == reference.loop.on_joint_states_raw
    return fast, reference


def _states(t_ns: int, q: float, v: float, names=ALL_JOINTS, effort: bool = True) -> bytes:
    n = len(names)
    i = list(names).index(JOINT)
    position, velocity = [0.0] * n, [0.0] * n
    position[i], velocity[i] = q, v
    msg = JointState(name=list(names), position=position, velocity=velocity,
                     effort=[0.5] * n if effort else [])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return serialize_message(msg)


def _state_of(node: SlaveNode):
    out, state = node.loop.last_output, node.loop.state
    return (state.last_command, state.last_stamp, state.ticks, state.saturated_ticks,
            node.loop.reading, None if out is None else (out.command, out.state, out.mode),
            state.latched, state.latch_reason, state.hold_position, state.brake_position,
            state.energised, state.waiting_since is None, state.master_lost,
            state.sensor_lost, state.woken_by_setpoints, node.loop.rejected,
            tuple(state.setpoints.items))


def _reading(rng: random.Random, lower: float, upper: float) -> tuple[float, float]:
    """A joint reading, mostly plausible, sometimes at or past a limit or absurd."""
    r = rng.random()
    if r < 0.02:
        return rng.choice([math.nan, math.inf, 1e9]), 0.0
    if r < 0.05:
        return 0.0, rng.choice([math.nan, -math.inf, 5e3])
    if r < 0.12:
        return rng.uniform(lower, upper), rng.choice([-1.0, 1.0]) * rng.uniform(5.0, 40.0)
    if r < 0.2:
        return rng.choice([lower, upper]) + rng.uniform(-0.05, 0.05), rng.uniform(-2, 2)
    return rng.uniform(lower, upper), rng.uniform(-3.0, 3.0)


def _setpoint(rng: random.Random, t_ns: int, lower: float, upper: float) -> Setpoint:
    r = rng.random()
    q = rng.uniform(lower - 0.1, upper + 0.1) if r < 0.2 else rng.uniform(lower, upper)
    v = rng.uniform(-30.0, 30.0) if r < 0.1 else rng.uniform(-2.0, 2.0)
    a = rng.uniform(-2000.0, 2000.0) if r < 0.15 else rng.uniform(-50.0, 50.0)
    ff = rng.uniform(-500.0, 500.0) if r < 0.1 else rng.uniform(-20.0, 20.0)
    return Setpoint(t_ns, q, v, a, ff, 5 * STEP_NS)


class _Delivery:
    """Messages to a slave's C tick: called by the executor (``executor``, one at a time),
    or as Fast DDS's receive thread takes them (``receive_thread``): armed from the node's
    state, a run of messages offered, then paused (the ticks written back to the node) and
    a message kept for Python handed over, in the order LeanExecutor and ReceiveThreadTick
    keep. Runs end at random, whenever the receive thread disarmed itself, and before
    anything else changes the node."""

    def __init__(self, node: SlaveNode, path: str, rng: random.Random):
        self.node, self.tick, self.path, self.rng = node, node._tick_callback, path, rng
        self.armed = False

    def message(self, raw: bytes) -> bool:
        """Deliver the /joint_states ``raw``; True if the node's state is its own again
        (compare it)."""
        return self._deliver(raw, self.tick, self.tick.offer)

    def setpoint(self, raw: bytes) -> bool:
        """Deliver the set-point ``raw``, as :meth:`message`."""
        return self._deliver(raw, self.node.loop.on_setpoint_raw, self.tick.offer_setpoint)

    def _deliver(self, raw: bytes, callback, offer) -> bool:
        if self.path == 'executor':
            callback(raw)
            return True
        if not self.armed:
            self.tick.resume()
            self.armed = True
        offer(raw)
        if self.tick.armed and self.rng.random() < 0.6:
            return False  # the receive thread goes on
        self.settle()
        return True

    def settle(self) -> None:
        """What the executor does before Python runs a callback of the node."""
        if self.path == 'executor' or not self.armed:
            return
        self.tick.pause()
        self.armed = False
        for raw in self.tick.take_setpoints():  # ReceiveThreadTick._hand_over's order
            self.node.loop.on_setpoint_raw(raw)
        kept = self.tick.take_handoff()
        if kept is not None:
            self.tick(kept)


def _raw_setpoint(rng: random.Random, sp: Setpoint, sent: list[Setpoint]) -> bytes:
    """``sp`` as the master sends it, or now and then a re-send, a stale or broken one, or
    one of another joint's."""
    r = rng.random()
    if r < 0.1 and sent:
        sp = rng.choice(sent[-10:])  # a re-send (stale, if its interval is over)
    elif r < 0.13:
        sp = Setpoint(sp.stamp_ns, math.nan, sp.velocity_rad_s)
    elif r < 0.16:
        sp = Setpoint(sp.stamp_ns, sp.position_rad, valid_for_ns=rng.choice([0, -STEP_NS]))
    elif r < 0.18:
        return serialize_message(setpoint_msg('left_knee_pitch', sp))
    elif r < 0.2:  # stamped beyond the lead a slave accepts, or valid for too long
        sp = rng.choice([Setpoint(sp.stamp_ns + 2 * 10**9, sp.position_rad),
                         Setpoint(sp.stamp_ns, sp.position_rad, valid_for_ns=10**9)])
    return SetpointWriter(JOINT).serialize(sp)


@pytest.mark.parametrize('path', ['executor', 'receive_thread'])
@pytest.mark.parametrize('mode,clock_mode', [('ppd', 'lockstep'), ('ctc', 'lockstep'),
                                              ('ppd', 'realtime'), ('ctc', 'realtime')])
def test_the_c_tick_leaves_the_state_the_python_tick_leaves_bit_for_bit(
        context, mode, clock_mode, path):
    fast, reference = _twins(context, mode, clock_mode)
    try:
        lim = fast.servo.config.limits
        rng = random.Random(f'{mode}-{clock_mode}')
        delivery = _Delivery(fast, path, random.Random(path))
        other_order = tuple(reversed(ALL_JOINTS))
        t, sent = 0, []
        for k in range(3300):
            r = rng.random()
            if r < 0.25 or k == 0:  # the master's next set-point (sometimes late or missing)
                sp = _setpoint(rng, t + rng.choice([0, 0, STEP_NS, -3 * STEP_NS]),
                               lim.lower_rad, lim.upper_rad)
                if rng.random() < 0.5:  # off the wire (filed in C in the receive thread)
                    raw = _raw_setpoint(rng, sp, sent)
                    if delivery.setpoint(raw):
                        reference.loop.on_setpoint_raw(raw)
                        assert repr(_state_of(fast)) == repr(_state_of(reference)), \
                            f'set-point before message {k} differs'
                    else:
                        reference.loop.on_setpoint_raw(raw)
                else:
                    delivery.settle()
                    for node in (fast, reference):
                        node.loop.on_valid_setpoint(sp)
                sent.append(sp)
            step = rng.random()
            if step < 0.05:
                pass  # the sim re-sends this step
            elif step < 0.07:
                t -= STEP_NS  # an older step arrives late
            elif step < 0.09:
                t += rng.choice([20, 150, 400]) * STEP_NS  # a gap: hold, then the brake
            else:
                t += STEP_NS
            q, v = _reading(rng, lim.lower_rad, lim.upper_rad)
            names = other_order if rng.random() < 0.02 else ALL_JOINTS
            stamp = max(t, 0)
            if rng.random() < 0.01:  # a reading stamped beyond any sim step: rejected
                stamp += rng.choice([1001, 5000, 2**31 * 1000 - 1]) * STEP_NS
            raw = _states(stamp, q, v, names, effort=rng.random() < 0.9)
            settled = delivery.message(raw)
            reference.loop.on_joint_states_raw(raw)
            if settled:  # repr: every float to the bit (repr round-trips exactly), NaN too
                assert repr(_state_of(fast)) == repr(_state_of(reference)), f'message {k} differs'
            if reference.servo.latched and rng.random() < 0.05:  # the master re-enables
                delivery.settle()
                for node in (fast, reference):
                    node.servo.enable()
        delivery.settle()
        assert repr(_state_of(fast)) == repr(_state_of(reference))
        c = fast._tick_callback
        assert c.ticks > 1000, f'only {c.ticks} of {fast.ticks} ticks in C: the test is moot'
        assert c.fallbacks > 100
        if path == 'receive_thread':
            rx_ticks, resent, older, handed, errors = c.rx_counts
            assert rx_ticks > 1000 and resent > 50 and older > 20 and handed > 100, c.rx_counts
            assert errors == 0
            filed, duplicates, for_python, dropped = c.rx_setpoint_counts
            assert filed > 100 and duplicates > 5 and for_python > 20, c.rx_setpoint_counts
            assert dropped == 0
    finally:
        fast.destroy_node()
        reference.destroy_node()


@pytest.mark.parametrize('mode', ['ppd', 'ctc'])
def test_with_a_state_listener_the_c_tick_publishes_the_state_python_would(context, mode):
    """The recorder listening: the C tick publishes the servo state itself (the C tick had
    handed every such tick to Python). Every state the reference publishes, the fast twin
    publishes too, with the same bytes: from Python where it fell back (captured), from C
    otherwise (taken off DDS by a raw reader of the topic)."""
    from lower_body_msgs_py import topics
    from lower_body_runtime import qos
    from std_msgs.msg import Float64MultiArray

    fast, reference = _twins(context, mode, 'realtime')
    listener = rclpy.create_node('state_listener', context=context)
    from_c: list[bytes] = []
    listener.create_subscription(Float64MultiArray, topics.state(JOINT), from_c.append,
                                 qos.CONTROL, raw=True)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    published: dict[str, list[bytes]] = {'fast': [], 'reference': []}
    try:
        for name, node in (('fast', fast), ('reference', reference)):
            node.loop.state.state_readers = 1  # as the matched event would set it
            node.loop.publish_state = published[name].append  # Python's publishes, captured
        end = time.monotonic() + 10
        while fast.pub_state.get_subscription_count() == 0 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        lim = fast.servo.config.limits
        rng = random.Random(f'state-{mode}')
        t, in_c = 0, 0
        for k in range(800):
            if rng.random() < 0.25 or k == 0:
                sp = _setpoint(rng, t, lim.lower_rad, lim.upper_rad)
                for node in (fast, reference):
                    node.loop.on_valid_setpoint(sp)
            t += STEP_NS
            q, v = _reading(rng, lim.lower_rad, lim.upper_rad)
            raw = _states(t, q, v)
            before = (fast._tick_callback.states, len(published['fast']))
            fast._tick_callback(raw)
            reference.loop.on_joint_states_raw(raw)
            if fast._tick_callback.states > before[0]:  # published in C: wait for it
                in_c += 1
                end = time.monotonic() + 5
                while not from_c and time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.01)
                assert from_c, f'message {k}: the C tick\'s state never arrived'
                published['fast'].append(from_c.pop(0))
            assert published['fast'] == published['reference'], f'message {k} differs'
            for node in (fast, reference):
                node.loop.state.state_readers = 1  # as the watchdog refreshes it
        assert in_c > 300, f'only {in_c} states published in C: the test is moot'
    finally:
        executor.shutdown()
        listener.destroy_node()
        fast.destroy_node()
        reference.destroy_node()


def test_set_points_kept_for_python_are_the_newest_sixteen_in_arrival_order(context):
    """Disarmed (Python runs a callback of the node), the receive thread queues every
    set-point for Python; more than the queue holds drops the oldest, counted."""
    fast, reference = _twins(context, 'ppd', 'lockstep')
    try:
        tick, writer = fast._tick_callback, SetpointWriter(JOINT)
        sent = [writer.serialize(Setpoint(k * STEP_NS, 0.01 * k)) for k in range(20)]
        for raw in sent:
            tick.offer_setpoint(raw)
        assert tick.take_setpoints() == sent[-16:]
        assert tick.rx_setpoint_counts == (0, 0, 20, 4)
        assert tick.take_setpoints() == []
    finally:
        fast.destroy_node()
        reference.destroy_node()


def test_a_resume_without_a_pause_keeps_the_set_points_filed_since(context):
    """The executor pauses before it resumes; if it did not, the snapshot would be read
    again from the node, which lacks the set-points filed in C: resume() then leaves the
    armed state alone, and the pause writes them back."""
    fast, reference = _twins(context, 'ppd', 'realtime')
    try:
        tick, writer = fast._tick_callback, SetpointWriter(JOINT)
        first = Setpoint(0, 0.1, 0.0, 0.0, 0.0, 5 * STEP_NS)
        fast.loop.on_valid_setpoint(first)
        fast._tick_callback(_states(0, 0.1, 0.0))  # the first tick: Python's
        assert tick.resume() and tick.armed
        second = Setpoint(5 * STEP_NS, 0.2, 0.0, 0.0, 0.0, 5 * STEP_NS)
        tick.offer_setpoint(writer.serialize(second))
        assert tick.rx_setpoint_counts[0] == 1 and fast.loop.state.setpoints.items == [first]
        assert not tick.resume() and tick.armed
        tick.pause()
        assert fast.loop.state.setpoints.items == [first, second]
        assert fast.loop.state.setpoints.items[0] is first  # kept where its stamp stays
    finally:
        fast.destroy_node()
        reference.destroy_node()


def test_a_destroyed_effort_publisher_is_an_error_not_a_crash(context):
    fast, reference = _twins(context, 'ppd', 'realtime')
    reference.destroy_node()
    try:
        fast.loop.on_valid_setpoint(Setpoint(0, 0.0, 0.0, 0.0, 0.0, 5 * STEP_NS))
        fast._tick_callback(_states(0, 0.0, 0.0))  # the first tick: Python's
        fast._tick_callback(_states(STEP_NS, 0.0, 0.0))
        assert fast._tick_callback.ticks == 1
        fast.destroy_publisher(fast.pub_effort)
        with pytest.raises(Exception, match='[Dd]estr|invalid'):
            fast._tick_callback(_states(2 * STEP_NS, 0.0, 0.0))
        assert fast.ticks == 2  # nothing was counted for the tick that could not publish
    finally:
        fast.destroy_node()


def test_the_python_tick_where_the_process_runs_python(context, monkeypatch):
    monkeypatch.setenv(acceleration.ENV, 'python')
    node = SlaveNode(context=context, parameter_overrides=[Parameter('joint', value=JOINT)])
    try:
        assert node._tick_callback == node.loop.on_joint_states_raw
    finally:
        node.destroy_node()


def test_the_c_tick_is_built_where_there_is_a_compiler():
    import shutil
    if shutil.which('cc') is None and shutil.which('gcc') is None:
        pytest.skip('no C compiler here')
    assert fast_tick.available()
