"""The executor's hot wait over rcl's C API (``_rclhot.c``): what it returns, and that the
executor serves the same callbacks through it as through rclpy's binding."""
from __future__ import annotations

import shutil
import time

import pytest
import rclpy
from lower_body_runtime import acceleration
from lower_body_runtime import executor as runtime
from rclpy._rclpy_pybind11 import RCLError
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

pytestmark = pytest.mark.dds


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('rclhot_test', context=context)
    yield node
    node.destroy_node()
    context.try_shutdown()


def test_the_extension_is_built_where_there_is_a_compiler():
    if shutil.which('cc') is None and shutil.which('gcc') is None:
        pytest.skip('no C compiler here: the executor runs its Python path')
    assert runtime._rclhot is not None, 'setup.py did not build lower_body_runtime._rclhot'
    assert runtime.hot_path() == 'rcl'


@pytest.mark.skipif(runtime._rclhot is None, reason='extension not built')
def test_wait_returns_the_indices_of_what_is_ready_and_take_the_published_bytes(node):
    hot = runtime._rclhot
    pubs = [node.create_publisher(JointState, f'/rclhot/t{k}', 10) for k in range(3)]
    subs = [node.create_subscription(JointState, f'/rclhot/t{k}', lambda _m: None, 10,
                                     raw=True) for k in range(3)]
    guard = node.create_guard_condition(lambda: None)
    handle = node.context.handle
    ws = _rclpy.WaitSet(3, 1, 0, 0, 0, 0, handle)
    sub_ptrs = tuple(s.handle.pointer for s in subs)
    guard_ptrs = (guard.handle.pointer,)

    t0 = time.monotonic()
    assert hot.wait(ws.pointer, sub_ptrs, (), guard_ptrs, 50_000_000) == ((), (), ())
    assert time.monotonic() - t0 >= 0.04  # the timeout was waited, not skipped

    msg = JointState(name=['a', 'b'], position=[1.0, -2.5], velocity=[0.25, 0.0])
    end = time.monotonic() + 5
    while pubs[2].get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.01)
    pubs[2].publish(msg)
    ready = ((), (), ())
    while not ready[0] and time.monotonic() < end:
        ready = hot.wait(ws.pointer, sub_ptrs, (), guard_ptrs, 100_000_000)
    assert ready == ((2,), (), ())
    assert deserialize_message(hot.take(sub_ptrs[2]), JointState) == msg
    assert hot.take(sub_ptrs[2]) is None  # drained
    assert hot.take(sub_ptrs[0]) is None  # never had one

    guard.trigger()
    assert hot.wait(ws.pointer, sub_ptrs, (), guard_ptrs, 1_000_000_000) == ((), (), (0,))
    for s in subs:
        node.destroy_subscription(s)
    node.destroy_guard_condition(guard)


@pytest.mark.skipif(runtime._rclhot is None, reason='extension not built')
def test_bad_arguments_raise_and_crash_nothing(node):
    hot = runtime._rclhot
    ws = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
    with pytest.raises(RCLError, match='wait set is not valid'):
        hot.wait(0, (), (), (), 0)
    with pytest.raises(TypeError):
        hot.wait(ws.pointer, [0], (), (), 0)  # a list, not a tuple
    with pytest.raises(ValueError, match='null handle'):
        hot.wait(ws.pointer, (0,), (), (), 0)
    with pytest.raises(ValueError, match='null handle'):
        hot.take(0)
    with pytest.raises(RCLError):  # more entities than the wait set holds
        sub = node.create_subscription(Empty, '/rclhot/full', lambda _m: None, 10)
        hot.wait(ws.pointer, (sub.handle.pointer, sub.handle.pointer), (), (), 0)
    with pytest.raises(TypeError):
        hot.set_error_type(42)


@pytest.mark.parametrize('path', ['rcl', 'python'])
def test_a_callback_destroying_a_reader_ready_in_the_same_wake_is_no_crash(
        node, monkeypatch, path):
    """Both readers have data in one wake-up; the first one's callback destroys the second.
    The C path holds raw pointers: it must end the wake-up there (rclpy's binding raised
    InvalidHandle instead), and the remaining reader is served after the lists are
    collected again."""
    if path == 'rcl' and runtime._rclhot is None:
        pytest.skip('extension not built')
    monkeypatch.setenv(acceleration.ENV, 'compiled' if path == 'rcl' else 'python')
    pub = node.create_publisher(Empty, '/rclhot/destroy', 10)
    got = []
    readers = {}

    def first(_m):
        got.append('first')
        if 'second' in readers:
            node.destroy_subscription(readers.pop('second'))

    readers['first'] = node.create_subscription(Empty, '/rclhot/destroy', first, 10)
    readers['second'] = node.create_subscription(
        Empty, '/rclhot/destroy', lambda _m: got.append('second'), 10)
    executor = runtime.LeanExecutor(context=node.context)
    assert executor._hot_path_rcl == (path == 'rcl')
    executor.add_node(node)
    end = time.monotonic() + 5
    while pub.get_subscription_count() < 2 and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    for _ in range(3):
        pub.publish(Empty())
    time.sleep(0.2)  # all queued on both readers before the wake-up
    while got.count('first') < 3 and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    assert got.count('first') == 3 and 'second' not in readers
    executor.shutdown()


@pytest.mark.skipif(runtime._rclhot is None, reason='extension not built')
def test_serve_runs_the_readers_of_bytes_in_c_until_python_has_to_act(node):
    hot = runtime._rclhot
    pub = node.create_publisher(Empty, '/rclhot/serve', 10)
    lazy_pub = node.create_publisher(Empty, '/rclhot/serve_lazy', 10)
    got = []
    sub = node.create_subscription(Empty, '/rclhot/serve', lambda _m: None, 10, raw=True)
    lazy = node.create_subscription(Empty, '/rclhot/serve_lazy', lambda _m: None, 10,
                                    raw=True)
    guard = node.create_guard_condition(lambda: None)
    ws = _rclpy.WaitSet(1, 1, 0, 0, 0, 0, node.context.handle)
    flags = hot.ServeFlags()
    assert not flags.shutdown and not flags.stop
    end = time.monotonic() + 5
    while (pub.get_subscription_count() == 0 or lazy_pub.get_subscription_count() == 0) \
            and time.monotonic() < end:
        time.sleep(0.01)

    def serve(seconds, callback=got.append, lazy_callback=lambda m: got.append(('lazy', m))):
        return hot.serve(flags, ws.pointer, (sub.handle.pointer,), (), (guard.handle.pointer,),
                         time.monotonic_ns() + round(seconds * 1e9), (callback,),
                         (lazy.handle.pointer,), (lazy_callback,))

    for _ in range(3):
        pub.publish(Empty())
    lazy_pub.publish(Empty())
    time.sleep(0.2)
    t0 = time.monotonic()
    assert serve(0.3) is None  # the deadline: everything served on the way
    assert time.monotonic() - t0 >= 0.25
    assert got[0][0] == 'lazy' and len(got) == 4  # the lazy one first, then the three
    assert all(isinstance(m, bytes) and m[:2] == b'\x00\x01' for m in got[1:])  # CDR bytes

    guard.trigger()  # Python's business: the ready indices, nothing served
    pub.publish(Empty())
    time.sleep(0.1)
    assert serve(1.0) in (((), (), (0,)), ((0,), (), (0,)))
    del got[:]

    def stop(msg):
        got.append(msg)
        flags.stop = True  # as set_lazy() or wake() would
    t0 = time.monotonic()
    pub.publish(Empty())
    pub.publish(Empty())
    assert serve(60.0, stop) is None and time.monotonic() - t0 < 30.0  # not at the deadline
    assert len(got) == 1  # it returned after the callback that asked it to
    flags.stop = False

    def fails(_msg):
        raise RuntimeError('a callback failed')
    with pytest.raises(RuntimeError, match='a callback failed'):
        serve(2.0, fails)
    with pytest.raises(ValueError, match='one callback per'):
        hot.serve(flags, ws.pointer, (sub.handle.pointer,), (), (), 0, (), (), ())
    flags.shutdown = True  # the executor shut down: back to Python, not at the deadline
    t0 = time.monotonic()
    assert serve(60.0) is None and time.monotonic() - t0 < 30.0
    with pytest.raises(TypeError):
        hot.serve(runtime.ServeFlags(), ws.pointer, (sub.handle.pointer,), (), (), 0, (sub,),
                  (), ())  # only the typed flags


def test_the_executor_keeps_its_flags_where_serve_reads_them(node):
    executor = runtime.LeanExecutor(context=node.context)
    flags = executor._serve_flags
    assert not flags.shutdown and not flags.stop
    executor._stop_serving = True
    assert flags.stop and executor._stop_serving
    executor._is_shutdown = True
    assert flags.shutdown and executor._is_shutdown


def test_spin_serves_readers_timers_and_lazy_switches_and_stops_at_shutdown():
    """LeanExecutor.spin() (the C serve loop where built): every message in order, the
    timer, a reader made lazy and eager again from a callback, a reader destroyed by a
    callback, and the return at shutdown."""
    import threading

    from rclpy.executors import ExternalShutdownException

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('spin_test', context=context)
    pub = node.create_publisher(Empty, '/rclhot/spin', 100)
    side_pub = node.create_publisher(Empty, '/rclhot/spin_side', 100)
    got, side, ticks = [], [], []
    readers = {}

    def on_message(msg):
        got.append(msg)
        if len(got) == 10:
            runtime.set_lazy(node, readers['side'], True)
        if len(got) == 20:
            runtime.set_lazy(node, readers['side'], False)
        if len(got) == 30:
            node.destroy_subscription(readers.pop('side'))

    readers['main'] = node.create_subscription(Empty, '/rclhot/spin', on_message, 100,
                                               raw=True)
    readers['side'] = node.create_subscription(Empty, '/rclhot/spin_side', side.append, 100,
                                               raw=True)
    node.create_timer(0.02, lambda: ticks.append(1))
    executor = runtime.LeanExecutor(context=context)
    executor.add_node(node)
    errors = []

    def run():
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except Exception as err:  # noqa: BLE001 - reported by the assertion below
            errors.append(err)
    thread = threading.Thread(target=run)
    thread.start()
    try:
        end = time.monotonic() + 5
        while (pub.get_subscription_count() == 0 or side_pub.get_subscription_count() == 0) \
                and time.monotonic() < end:
            time.sleep(0.01)
        for k in range(40):
            pub.publish(Empty())
            if k < 25:
                side_pub.publish(Empty())
            time.sleep(0.005)
        while len(got) < 40 and time.monotonic() < end:
            time.sleep(0.01)
        assert len(got) == 40 and len(side) == 25 and len(ticks) >= 5
        assert executor._serving == (runtime.hot_path() == 'rcl')
    finally:
        context.try_shutdown()
        thread.join(5)
    assert not thread.is_alive() and not errors
    node.destroy_node()
