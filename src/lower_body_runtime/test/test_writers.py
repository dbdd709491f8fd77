"""The writer sets (``writers.py``, ``_writers.c``) and the takes that check them: the
compiled set against its Python twin under the same random operations, and every take
path (``_rclhot.take``/``serve``, the receive thread, the ctypes take of the Python path,
both executors) dropping a foreign writer's samples."""
from __future__ import annotations

import random
import time

import pytest
import rclpy
from lower_body_runtime import executor as runtime
from lower_body_runtime import writers
from lower_body_runtime.receive_thread import ReceiveThreadCallbacks
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from std_msgs.msg import String

compiled = pytest.mark.skipif(writers._writers is None, reason='_writers not built')


def test_the_python_twin_admits_the_allowed_and_lists_the_others():
    ws, woken = writers.PyWriterSet(), []
    ws.set_wake(lambda: woken.append(1))
    a, b, c = (bytes([k]) * 16 for k in (1, 2, 3))
    ws.set_allowed([a])
    assert [ws.admit(g) for g in (a, b, b, c, a)] == [True, False, False, False, True]
    assert ws.counts == (2, 3, 0, 2) and len(woken) == 2
    assert ws.foreign() == ((b, 2), (c, 1))
    ws.set_allowed([a, b, b])  # b now allowed: unlisted, counts kept
    assert ws.allowed() == (a, b) and ws.foreign() == ((c, 1),)
    with pytest.raises(ValueError):
        ws.admit(b'short')
    with pytest.raises(ValueError):
        ws.set_allowed([bytes([k]) * 16 for k in range(9)])


@compiled
def test_the_compiled_set_does_what_the_python_twin_does_bit_for_bit():
    rng = random.Random(7)
    pool = [rng.randbytes(16) for _ in range(24)]
    twin, ws = writers.PyWriterSet(), writers._writers.WriterSet()
    woken = []
    twin.set_wake(lambda: woken.append(1))
    for step in range(5000):
        op = rng.random()
        if op < 0.05:
            gids = rng.sample(pool, rng.randint(0, 10))
            gids += rng.sample(gids, min(len(gids), rng.randint(0, 2)))  # duplicates
            outcomes = []
            for s in (twin, ws):
                try:
                    s.set_allowed(gids)
                    outcomes.append(None)
                except ValueError as err:
                    outcomes.append(str(err))
            assert outcomes[0] == outcomes[1], step
        else:
            gid = rng.choice(pool)
            assert twin.admit(gid) == ws.admit(gid), step
        assert twin.counts == ws.counts, step
        assert twin.foreign() == ws.foreign(), step
        assert twin.allowed() == ws.allowed(), step
    assert ws.counts[2] > 0 and ws.counts[1] > 0  # the list overflowed on the way
    assert len(woken) == ws.counts[3]


@pytest.fixture
def pair(context):
    """A reader and two writers (an allowed one of node 'ours', a foreign one of node
    'stranger'), matched; the reader restricted to 'ours' through the graph's GIDs."""
    ours = rclpy.create_node('ours', context=context)
    stranger = rclpy.create_node('stranger', context=context)
    good = ours.create_publisher(String, '/writers_test', 100)
    bad = stranger.create_publisher(String, '/writers_test', 100)
    sub = ours.create_subscription(String, '/writers_test', lambda m: None, 100, raw=True)
    end = time.monotonic() + 10
    while (good.get_subscription_count() == 0 or bad.get_subscription_count() == 0
           or len(ours.get_publishers_info_by_topic('/writers_test')) < 2):
        assert time.monotonic() < end
        time.sleep(0.01)
    gids = {i.node_name: bytes(i.endpoint_gid)
            for i in ours.get_publishers_info_by_topic('/writers_test')}
    yield ours, sub, good, bad, gids
    stranger.destroy_node()
    ours.destroy_node()


def _publish_both(good, bad, n=3):
    for k in range(n):
        bad.publish(String(data=f'bad {k}'))
        good.publish(String(data=f'good {k}'))
    time.sleep(0.2)


@pytest.mark.dds
@pytest.mark.parametrize('kind', ['python', 'compiled'])
def test_a_take_gives_only_the_allowed_writers_samples(pair, kind):
    if kind == 'compiled' and (writers._writers is None or runtime._rclhot is None):
        pytest.skip('not built')
    ours, sub, good, bad, gids = pair
    ws = writers.PyWriterSet() if kind == 'python' else writers._writers.WriterSet()
    assert len(gids['ours']) == 16  # the graph's endpoint GID: rmw's 16 bytes
    ws.set_allowed([gids['ours']])
    _publish_both(good, bad)
    got = []
    while True:
        if kind == 'python':
            taken = writers.take_checked(sub, ws)
            raw = None if taken is None else taken[0]
        else:
            raw = runtime._rclhot.take(sub.handle.pointer, ws)
        if raw is None:
            break
        got.append(raw)
    assert [r[8:-1].rstrip(b'\0').decode() for r in got] == ['good 0', 'good 1', 'good 2']
    assert ws.counts[:2] == (3, 3)
    assert ws.foreign() == ((gids['stranger'], 3),)  # the sample's GID is the graph's


@pytest.mark.dds
@pytest.mark.parametrize('kind', ['python', 'compiled'])
def test_the_executors_serve_only_the_allowed_writers_samples(pair, kind, monkeypatch):
    if kind == 'compiled' and (writers._writers is None or runtime._rclhot is None):
        pytest.skip('not built')
    ours, sub, good, bad, gids = pair
    got = []
    sub.callback = got.append
    ws = writers.PyWriterSet() if kind == 'python' else writers._writers.WriterSet()
    ws.set_allowed([gids['ours']])
    writers.restrict(sub, ws)
    for make in (runtime.LeanExecutor, runtime.CheckedSingleThreadedExecutor):
        got.clear()
        executor = make(context=ours.context)
        executor.add_node(ours)
        _publish_both(good, bad)
        end = time.monotonic() + 2
        while len(got) < 3 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        executor.spin_once(timeout_sec=0.05)
        executor.remove_node(ours)
        executor.shutdown()
        assert len(got) == 3 and all(b'good' in m for m in got), (make, got)


@pytest.mark.dds
@compiled
def test_the_receive_thread_calls_back_only_the_allowed_writers_samples(pair):
    ours, sub, good, bad, gids = pair
    got = []
    sub.callback = got.append
    ws = writers._writers.WriterSet()
    ws.set_allowed([gids['ours']])
    writers.restrict(sub, ws)
    calls = ReceiveThreadCallbacks(ours, [sub])
    if not calls.attach():
        pytest.skip('this rmw has no on-new-message callback')
    try:
        _publish_both(good, bad)
        end = time.monotonic() + 2
        while len(got) < 3 and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        calls.detach()
    assert len(got) == 3 and all(b'good' in m for m in got)
    assert ws.counts[:2] == (3, 3)


@pytest.mark.dds
@compiled
def test_a_new_foreign_writer_triggers_the_wake_guard_once(pair):
    ours, sub, good, bad, gids = pair
    woken = []
    guard = ours.create_guard_condition(lambda: woken.append(1))
    ws = writers._writers.WriterSet()
    writers.set_wake(ws, guard)
    ws.set_allowed([gids['ours']])
    _publish_both(good, bad, n=5)
    while runtime._rclhot.take(sub.handle.pointer, ws) is not None:
        pass
    ws_set = _rclpy.WaitSet(0, 1, 0, 0, 0, 0, ours.context.handle)
    ws_set.clear_entities()
    ws_set.add_guard_condition(guard.handle)
    ws_set.wait(0)
    assert ws_set.get_ready_entities('guard_condition') == [guard.handle.pointer]
    assert ws.counts[3] == 1


@pytest.mark.dds
@compiled
def test_serve_calls_back_only_the_allowed_writers_samples(pair):
    if runtime._rclhot is None:
        pytest.skip('not built')
    ours, sub, good, bad, gids = pair
    ws = writers._writers.WriterSet()
    ws.set_allowed([gids['ours']])
    guard = ours.create_guard_condition(lambda: None)
    wait_set = _rclpy.WaitSet(1, 1, 0, 0, 0, 0, ours.context.handle)
    got = []
    _publish_both(good, bad)
    runtime._rclhot.serve(runtime._rclhot.ServeFlags(), wait_set.pointer,
                          (sub.handle.pointer,), (), (guard.handle.pointer,),
                          time.monotonic_ns() + 300_000_000, (got.append,), (), (), (ws,), ())
    assert len(got) == 3 and all(b'good' in m for m in got)
    assert ws.counts[:2] == (3, 3)
    with pytest.raises(TypeError):  # the Python twin is no compiled set
        runtime._rclhot.take(sub.handle.pointer, writers.PyWriterSet())
