"""A node process ends cleanly however its stop signal lands (no traceback, its exit code)."""
from __future__ import annotations

import signal

import pytest
import rclpy
from lower_body_runtime import acceleration
from lower_body_runtime.node_process import spin_until_shutdown
from rclpy.node import Node


class _StopsThenGetsInterrupted(Node):
    """Asks to stop, then sees the KeyboardInterrupt of the same Ctrl-C during clean-up."""

    def __init__(self, context):
        super().__init__('interrupted_during_clean_up', context=context)
        self.exit_code = 3
        self.destroyed = 0
        self.create_timer(0.01, lambda: self.context.try_shutdown())

    def destroy_node(self):
        self.destroyed += 1
        if self.destroyed == 1:
            raise KeyboardInterrupt
        return super().destroy_node()


def test_a_keyboard_interrupt_during_clean_up_is_not_a_crash():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = _StopsThenGetsInterrupted(context)
    from lower_body_runtime import node_process
    from lower_body_runtime.executor import LeanExecutor
    saved, sigint = node_process.make_executor, signal.getsignal(signal.SIGINT)
    node_process.make_executor = lambda: LeanExecutor(context=context)
    try:
        assert spin_until_shutdown(node) == 3
    finally:
        node_process.make_executor = saved
        signal.signal(signal.SIGINT, sigint)  # the clean-up ignores SIGINT from then on
    assert node.destroyed == 1      # destroyed once, not twice
    Node.destroy_node(node)  # for real now (its override raised first): a node left to the
    # garbage collector stays on the graph, where test_cli would list it


BUSY_NODE = '''
import os, signal, sys, threading, time
from lower_body_runtime.node_process import run_node
from rclpy.node import Node


class Busy(Node):
    """A callback that runs Python for 0.5 s; SIGINT arrives in the middle of it."""

    def __init__(self):
        super().__init__('busy')
        self.create_timer(0.05, self._busy)
        self.fired = False

    def _busy(self):
        if self.fired:
            return
        self.fired = True
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            pass
        print('callback completed', flush=True)


sys.exit(run_node('busy', Busy))
'''


def _run_script(tmp_path, name: str, source: str):
    """``source`` run as a script of its own (its own rclpy, DDS participant and exit)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    script = tmp_path / name
    script.write_text(source)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60, env=env)


def test_ctrl_c_stops_a_node_between_callbacks_never_inside_one(tmp_path):
    """The recorder wrote half an MCAP record when Ctrl-C raised inside its callback."""
    done = _run_script(tmp_path, 'busy.py', BUSY_NODE)
    assert done.returncode == 0, done.stderr
    assert 'callback completed' in done.stdout
    assert 'Traceback' not in done.stderr and 'KeyboardInterrupt' not in done.stderr


HALF_BUILT_NODE = '''
import sys, weakref
from lower_body_msgs_py.errors import ConfigError
from lower_body_runtime.node_process import run_node
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from std_msgs.msg import Empty

built = []


class BadParameters(Node):
    """A node that, like every stack node, validates its parameters after creating itself
    and a publisher whose event callback is one of its methods (a reference cycle)."""

    def __init__(self):
        super().__init__('half_built')
        self.create_publisher(Empty, 'x', 1, event_callbacks=PublisherEventCallbacks(
            matched=self._matched))
        built.append(weakref.ref(self))
        raise ConfigError('parameters of node /half_built', 'gain', 'a number > 0', -1.0)

    def _matched(self, _info):
        pass


code = run_node('half_built', BadParameters)
print('collected' if built[0]() is None else 'still alive', flush=True)
sys.exit(code)
'''


def test_a_node_that_fails_its_parameters_is_destroyed_before_main_returns(tmp_path):
    """Its DDS participant must go inside the teardown deadline, not at interpreter exit,
    where Fast DDS's teardown hang could keep a failed node alive indefinitely."""
    done = _run_script(tmp_path, 'half_built.py', HALF_BUILT_NODE)
    assert done.returncode == 2, done.stderr
    assert "half_built: parameters of node /half_built: key 'gain': expected a number > 0" \
        in done.stderr
    assert done.stdout.strip() == 'collected'
    assert 'Traceback' not in done.stderr


def test_callbacks_left_in_a_wake_after_one_shut_the_context_down_do_not_crash_the_spin():
    """The master shuts down from a callback; the /joint_states already taken in the same
    wake would make it publish on the dead context (RCLError out of spin). The shutdown
    wakes the executor (rclpy calls its ``wake()``), which ends the wake-up there: the
    other queued messages see no callback on the dead context."""
    import os
    import time

    from lower_body_runtime.executor import LeanExecutor
    from std_msgs.msg import Empty

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('shuts_down_mid_wake', context=context)
    pub = node.create_publisher(Empty, '/shutdown_mid_wake', 10)
    seen = []

    def on_message(_msg):
        seen.append(1)
        if len(seen) == 1:
            context.try_shutdown()
        else:
            pub.publish(Empty())  # on a dead context: RCLError

    node.create_subscription(Empty, '/shutdown_mid_wake', on_message, 10)
    for _ in range(5):
        pub.publish(Empty())
    time.sleep(0.5)  # all five queued before the first wake
    executor = LeanExecutor(context=context)
    executor.add_node(node)
    executor.spin()  # returns, no RCLError
    node.destroy_node()  # not left to the garbage collector: it would stay on the graph
    assert len(seen) == 1 and not context.ok()


@pytest.mark.parametrize('path', ['rcl', 'python'])
def test_requested_event_handlers_are_served_and_rclpy_defaults_are_the_slow_tier(
        monkeypatch, path):
    """A liveliness handler the node asked for is polled every cold period; the warning-only
    handlers rclpy adds to every publisher and subscription are not in that tier. The lapse
    is reported within a lease and a few cold periods, not at the next slow poll (1 s): the
    C cold poll must take the event (rclpy's take_data takes only after is_ready), or a
    killed slave is reported late."""
    import time

    from lower_body_runtime import executor, qos
    from lower_body_runtime.executor import LeanExecutor, _is_default_event_handler
    from rclpy.event_handler import SubscriptionEventCallbacks
    from std_msgs.msg import Empty

    if path == 'rcl' and executor._rclhot is None:
        pytest.skip('extension not built')
    monkeypatch.setenv(acceleration.ENV, 'compiled' if path == 'rcl' else 'python')

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Node('tiers', context=context)
        changes = []
        pub = node.create_publisher(Empty, '/tiers/heartbeat', qos.supervised(0.05))
        node.create_subscription(
            Empty, '/tiers/heartbeat', lambda _m: None, qos.supervised(0.05),
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=lambda info: changes.append(info.alive_count)))
        executor = LeanExecutor(context=context)
        executor.add_node(node)
        executor._collect()
        requested = executor._lists[5]
        defaults = [w for w in node.waitables if _is_default_event_handler(w)]
        # 2 per publisher and subscription, the node's own /rosout and parameter events too
        assert len(requested) == 1 and len(defaults) >= 4
        assert requested[0] not in defaults
        end = time.monotonic() + 5
        last_assertion = time.monotonic()
        while changes[-1:] != [0] and time.monotonic() < end:
            if not changes:
                pub.assert_liveliness()
                last_assertion = time.monotonic()
            executor.spin_once(timeout_sec=0.01)
        lapse_reported_s = time.monotonic() - last_assertion
        assert changes[:1] == [1] and changes[-1] == 0  # alive, then the lease lapsed
        assert lapse_reported_s < 0.8, f'lapse reported {lapse_reported_s:.3f} s after'
        assert (executor._cold_rcl is not None) == (path == 'rcl')
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.parametrize('with_liveliness_handler', [True, False])
def test_a_reader_replaced_by_a_callback_is_served_anew_without_a_crash(
        with_liveliness_handler):
    """A node replaces a reader from a callback (e.g. the master a slave's heartbeat
    reader). A destroyed reader left in the executor's lists would end the node at the next
    wake-up with InvalidHandle (its liveliness handler, a cold-tier entity) or, caught as a
    failed callback, leave the lists stale for good with "subscription argument is null"
    (the reader itself, every hot wake), so the new reader would never be served. The new
    reader must be served: its messages arrive, and so does its liveliness 'alive' (the
    writer asserts only once the reader is replaced: a participant that saw the writer
    alive already would not report it again)."""
    import time

    from lower_body_runtime import qos
    from lower_body_runtime.executor import LeanExecutor
    from rclpy.event_handler import SubscriptionEventCallbacks
    from std_msgs.msg import Empty

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Node('replaces_a_reader', context=context)
        pub = node.create_publisher(Empty, '/replaced/heartbeat', qos.supervised(0.5))
        alive, received = {}, {}

        def watch(name):
            events = (SubscriptionEventCallbacks(
                liveliness=lambda info: alive.__setitem__(name, info.alive_count))
                if with_liveliness_handler else None)
            return node.create_subscription(
                Empty, '/replaced/heartbeat',
                lambda _m: received.__setitem__(name, received.get(name, 0) + 1),
                qos.supervised(0.5), event_callbacks=events)

        readers = {'reader': watch('first')}

        def replace():
            if 'second' not in readers:
                node.destroy_subscription(readers['reader'])
                readers['reader'] = readers['second'] = watch('second')

        node.create_timer(0.05, replace)
        executor = LeanExecutor(context=context)
        executor.add_node(node)
        end = time.monotonic() + 5
        while time.monotonic() < end and not (
                received.get('second', 0) > 3
                and (alive.get('second') == 1 or not with_liveliness_handler)):
            if 'second' in readers:
                pub.assert_liveliness()
                pub.publish(Empty())
            executor.spin_once(timeout_sec=0.01)
        assert received.get('second', 0) > 3 and 'first' not in received
        if with_liveliness_handler:
            assert alive == {'second': 1}
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()


def _dds_choice(monkeypatch, **env):
    from lower_body_runtime import dds_profile

    for key in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                'FASTDDS_BUILTIN_TRANSPORTS', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                dds_profile._STACK_DDS_CHOICE, dds_profile.MULTICAST_ENV):
        monkeypatch.delenv(key, raising=False)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    dds_profile.use_stack_dds_profile()
    import os
    return (os.path.basename(os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')),
            os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'))


def test_the_stack_profile_on_one_host_is_udp_and_elsewhere_leaves_the_transports(monkeypatch):
    """LOCALHOST: the localhost UDP profile under SYSTEM_DEFAULT (rmw would put shared memory
    in); SUBNET, chosen transports or the user's own profile file: as they are."""
    assert _dds_choice(monkeypatch, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST') == (
        'fastdds_profiles_localhost.xml', 'SYSTEM_DEFAULT')
    assert _dds_choice(monkeypatch, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                       LOWER_BODY_MULTICAST='0') == (
        'fastdds_profiles_localhost_unicast.xml', 'SYSTEM_DEFAULT')
    assert _dds_choice(monkeypatch, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET') == (
        'fastdds_profiles.xml', 'SUBNET')
    assert _dds_choice(monkeypatch, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                       FASTDDS_BUILTIN_TRANSPORTS='SHM') == ('fastdds_profiles.xml', 'LOCALHOST')
    assert _dds_choice(monkeypatch, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                       FASTRTPS_DEFAULT_PROFILES_FILE='/mine.xml') == ('mine.xml', 'LOCALHOST')


@pytest.mark.parametrize('env, summary', [
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, '/joint_states multicast on lo'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'LOWER_BODY_MULTICAST': '0'},
     'all unicast'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, 'DISCOVERY_RANGE=SUBNET'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'},
     'your profile file /mine.xml'),
])
def test_the_start_up_line_says_what_the_stack_chose(monkeypatch, env, summary):
    from lower_body_runtime import dds_profile

    _dds_choice(monkeypatch, **env)
    assert summary in dds_profile.stack_dds_summary()


def test_a_process_started_by_a_stack_node_inherits_the_choice_unless_it_sets_its_own(
        monkeypatch):
    """A child inherits SYSTEM_DEFAULT and the localhost profile: still the stack's choice
    for LOCALHOST; a child given SUBNET and UDPv4 (the two-host tests) gets the timing
    profile, not the 127.0.0.1-only one."""
    import os

    from lower_body_runtime import dds_profile

    _dds_choice(monkeypatch, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    dds_profile.use_stack_dds_profile()  # the child, same environment
    assert os.path.basename(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE']) == \
        'fastdds_profiles_localhost.xml'
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    dds_profile.use_stack_dds_profile()
    assert (os.path.basename(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE']),
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']) == ('fastdds_profiles.xml', 'SUBNET')


def _profiles(name):
    import xml.etree.ElementTree as ET
    from pathlib import Path

    import lower_body_runtime

    root = ET.parse(Path(lower_body_runtime.__file__).parent / name).getroot()
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    return root, ns


def _times(element, ns):
    """A profile's <times>, as {setting: (sec, nanosec)}."""
    return {t.tag.split('}')[1]: tuple(int(v.text) for v in t)
            for t in element.find('p:times', ns)}


def test_both_profiles_carry_the_same_timing():
    """The default writer and reader timing is the same in both files, and every named
    reader profile (which replaces the default one for its topic) repeats it."""
    def defaults(name):
        root, ns = _profiles(name)
        return {kind: _times(e, ns) for kind in ('data_writer', 'data_reader')
                for e in root.findall(f'p:{kind}', ns) if e.get('is_default_profile') == 'true'}

    both = defaults('fastdds_profiles.xml')
    assert set(both) == {'data_writer', 'data_reader'}
    assert defaults('fastdds_profiles_localhost.xml') == both
    root, ns = _profiles('fastdds_profiles_localhost.xml')
    named = [e for e in root.findall('p:data_reader', ns) if e.get('is_default_profile') != 'true']
    assert {e.get('profile_name') for e in named} == {'/joint_states', '/bench_synth/joint_states'}
    for e in named:
        assert _times(e, ns) == both['data_reader'], e.get('profile_name')


def test_the_unicast_profile_is_the_localhost_one_without_its_multicast_readers():
    import xml.etree.ElementTree as ET

    def profiles(name):
        root, ns = _profiles(name)
        for e in root.iter():  # the layout is no part of the profile
            e.text = e.text.strip() if e.text and e.text.strip() else None
            e.tail = None
        return [ET.tostring(e) for e in root
                if e.find('p:multicastLocatorList', ns) is None], len(root)

    multicast, n_multicast = profiles('fastdds_profiles_localhost.xml')
    unicast, n_unicast = profiles('fastdds_profiles_localhost_unicast.xml')
    assert unicast == multicast and n_unicast == len(unicast) < n_multicast


def test_every_multicast_reader_profile_shares_one_group_and_the_domains_port():
    """Fast DDS opens one receive socket per port, bound to the first multicast group it
    joins there; a second group on that port is joined but never received. With /clock on
    a group of its own at the same port, the slaves (whose /clock reader came first) would
    never get a /joint_states sample, and the sim would stay at step 0 re-sending it. So one
    group, at port 0 (the domain's user multicast port)."""
    root, ns = _profiles('fastdds_profiles_localhost.xml')
    locators = {(u.find('p:address', ns).text, u.find('p:port', ns).text)
                for u in root.iterfind('.//p:multicastLocatorList/p:locator/p:udpv4', ns)}
    assert locators == {('239.255.42.1', '0')}


MULTICAST_PROBE = """
import json, sys, time
from lower_body_runtime.dds_profile import use_stack_dds_profile
use_stack_dds_profile()
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

role, samples = sys.argv[1], int(sys.argv[2])
rclpy.init()
node = rclpy.create_node('mc_probe_' + role)
if role == 'writer':  # once both readers are there: the samples, 20 ms apart
    pub = node.create_publisher(JointState, '/joint_states', 10)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 1.0  # the writer learns both readers' locators
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    for k in range(samples):
        pub.publish(JointState(name=['probe_%04d' % k], position=[float(k)]))
        time.sleep(0.02)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({'matched': pub.get_subscription_count()}))
else:  # a reader: every sample it gets, until 1.5 s without one after the first
    got, last = set(), time.monotonic() + 60
    node.create_subscription(JointState, '/joint_states', lambda m: got.add(m.name[0]),
                             qos_profile_sensor_data)
    while time.monotonic() < last + (1.5 if got else 0):
        n = len(got)
        rclpy.spin_once(node, timeout_sec=0.05)
        if len(got) > n:
            last = time.monotonic()
    print(json.dumps({'got': len(got)}))
# What was measured is out. Fast DDS 2.14 can stay stuck deleting a participant (seen here:
# a reader that had printed its count and never exited): the nodes' own teardown deadline
# ends the probe then, with exit code 0, instead of the test's 120 s timeout.
sys.stdout.flush()
from lower_body_runtime.node_process import teardown_deadline
with teardown_deadline(10.0, 0, 'mc_probe_' + role):
    node.destroy_node()
    rclpy.shutdown()
"""


@pytest.mark.parametrize('multicast', ['1', '0'])
def test_on_one_host_a_joint_states_sample_is_one_datagram_for_all_readers(multicast):
    """A writer and two /joint_states readers in three processes (within one process Fast
    DDS delivers without the network): each sample reaches both readers, and a listener
    of our own on the group sees it exactly once (one datagram, not one per reader),
    arriving on the loopback interface. With ``LOWER_BODY_MULTICAST=0`` the readers still
    get every sample and the group gets none."""
    import json
    import os
    import socket
    import struct
    import subprocess
    import sys

    root, ns = _profiles('fastdds_profiles_localhost.xml')
    [reader] = [e for e in root.findall('p:data_reader', ns)
                if e.get('profile_name') == '/joint_states']
    group = reader.find('p:multicastLocatorList/p:locator/p:udpv4/p:address', ns).text
    assert reader.find('p:multicastLocatorList/p:locator/p:udpv4/p:port', ns).text == '0'
    port = 7401 + 250 * int(os.environ['ROS_DOMAIN_ID'])  # Fast DDS's user multicast port
    ip_pktinfo = 8  # <linux/in.h>; not in Python's socket module
    tap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tap.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    tap.setsockopt(socket.IPPROTO_IP, ip_pktinfo, 1)
    tap.bind((group, port))
    tap.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                   socket.inet_aton(group) + socket.inet_aton('127.0.0.1'))
    tap.setblocking(False)
    env = {k: v for k, v in os.environ.items()
           if k not in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                        'FASTDDS_BUILTIN_TRANSPORTS', 'LOWER_BODY_STACK_DDS_CHOICE')}
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['LOWER_BODY_MULTICAST'] = multicast
    samples = 20
    procs = [subprocess.Popen([sys.executable, '-c', MULTICAST_PROBE, role, str(samples)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for role in ('reader', 'reader', 'writer')]
    try:
        outs = [p.communicate(timeout=120) for p in procs]
    finally:
        for p in procs:
            p.kill()
    for p, (_out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-2000:]
    seen, interfaces = {}, set()
    while True:
        try:
            data, anc, _, _ = tap.recvmsg(65536, 64)
        except BlockingIOError:
            break
        for level, kind, value in anc:
            if (level, kind) == (socket.IPPROTO_IP, ip_pktinfo):
                interfaces.add(socket.if_indextoname(struct.unpack('i', value[:4])[0]))
        for k in range(samples):
            if b'probe_%04d' % k in data:
                seen[k] = seen.get(k, 0) + 1
    tap.close()
    results = [json.loads(out.splitlines()[-1]) for out, _ in outs]
    assert results == [{'got': samples}, {'got': samples}, {'matched': 2}]
    if multicast == '1':
        assert seen == {k: 1 for k in range(samples)} and interfaces == {'lo'}
    else:
        assert seen == {} and interfaces == set()


SHM_PROBE = """
import time
from lower_body_runtime.dds_profile import use_stack_dds_profile
use_stack_dds_profile()
import rclpy
from std_msgs.msg import Empty
rclpy.init()
node = rclpy.create_node('shm_probe')
node.create_publisher(Empty, '/shm_probe', 10)
time.sleep(0.3)
print(sum('/dev/shm/fastrtps' in line for line in open('/proc/self/maps')))
"""


def test_a_stack_node_on_one_host_maps_no_shared_memory():
    """Measured in the process itself (/proc/self/maps), not taken from the configuration."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items()
           if k not in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                        'FASTDDS_BUILTIN_TRANSPORTS', 'LOWER_BODY_STACK_DDS_CHOICE')}
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    out = subprocess.run([sys.executable, '-c', SHM_PROBE], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.stdout.split()[-1:] == ['0'], out.stderr[-2000:]


def test_raw_publish_delivers_the_same_bytes_and_refuses_a_destroyed_publisher():
    """The loop's publish without rclpy's wrapper: a subscriber gets the bytes unchanged;
    after destroy rcl refuses with an error (Publisher.publish: InvalidHandle), no crash;
    another rclpy falls back to the wrapper."""
    import time

    from lower_body_msgs_py.cdr import JointStateWriter
    from lower_body_runtime.executor import LeanExecutor, raw_publish
    from rclpy._rclpy_pybind11 import RCLError
    from sensor_msgs.msg import JointState

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('raw_publish', context=context)
        pub = node.create_publisher(JointState, '/raw_publish_test', 10)
        got = []
        node.create_subscription(JointState, '/raw_publish_test', got.append, 10, raw=True)
        executor = LeanExecutor(context=context)
        executor.add_node(node)
        publish = raw_publish(pub)
        assert publish is not pub.publish  # the binding, not the wrapper
        sent = [JointStateWriter(['a'], 0, 0, 1).serialize(k, effort=(k / 3,)) for k in range(5)]
        end = time.monotonic() + 5.0
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for raw in sent:
            publish(raw)
        while len(got) < 5 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert got == sent
        pub.destroy()
        with pytest.raises(RCLError, match='publisher pointer is invalid'):
            publish(sent[0])
        node.destroy_node()
    finally:
        context.try_shutdown()

    class _OtherRclpy:
        def publish(self, msg):
            pass
    other = _OtherRclpy()
    assert raw_publish(other) == other.publish


@pytest.mark.parametrize('path', ['rcl', 'python'])
def test_a_lazy_reader_never_wakes_the_executor_and_is_served_before_the_next_wake(
        monkeypatch, path):
    """A lazy reader's messages never wake the executor: they are served when its wait ends
    (a timeout, or another entity), before the callbacks of what woke it (a slave files its
    set-points before the tick of the /joint_states that woke it), and at the cold poll."""
    import time

    from lower_body_runtime import executor as runtime
    from std_msgs.msg import Empty

    if path == 'rcl' and runtime._rclhot is None:
        pytest.skip('extension not built')
    monkeypatch.setenv(acceleration.ENV, 'compiled' if path == 'rcl' else 'python')
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('lazy_reader', context=context)
        lazy_pub = node.create_publisher(Empty, '/lazy/filed', 10)
        wake_pub = node.create_publisher(Empty, '/lazy/wakes', 10)
        order = []
        lazy = node.create_subscription(Empty, '/lazy/filed', lambda _m: order.append('lazy'),
                                        10, raw=True)
        node.create_subscription(Empty, '/lazy/wakes', lambda _m: order.append('wake'), 10,
                                 raw=True)
        executor = runtime.LeanExecutor(context=context)
        executor.cold_period_s = 0.5  # a cold poll is not what serves it in the first part
        executor.add_node(node)
        end = time.monotonic() + 5
        while (lazy_pub.get_subscription_count() == 0
               or wake_pub.get_subscription_count() == 0) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        runtime.set_lazy(node, lazy, True)
        for _ in range(2):
            executor.spin_once(timeout_sec=0.01)  # the cold poll due right now, done
        assert executor._hot_lazy_idx and len(executor._hot_wait_idx) == 1
        executor._next_cold_ns = time.monotonic_ns() + 10**10
        lazy_pub.publish(Empty())
        lazy_pub.publish(Empty())
        time.sleep(0.1)
        t0 = time.monotonic()
        executor.spin_once(timeout_sec=0.2)
        assert time.monotonic() - t0 >= 0.15  # they did not wake the executor,
        assert order == ['lazy', 'lazy']  # and were served when its wait ended
        lazy_pub.publish(Empty())
        time.sleep(0.1)
        wake_pub.publish(Empty())
        t0 = time.monotonic()
        end = t0 + 5
        while 'wake' not in order and time.monotonic() < end:
            executor.spin_once(timeout_sec=2.0)
        assert time.monotonic() - t0 < 0.8  # woken by the other reader, not by the timeout,
        assert order == ['lazy', 'lazy', 'lazy', 'wake']  # the lazy one served first

        executor.cold_period_s = 0.02
        executor._next_cold_ns = 0
        lazy_pub.publish(Empty())
        t0 = time.monotonic()
        end = t0 + 5
        while order.count('lazy') < 4 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert order.count('lazy') == 4 and time.monotonic() - t0 < 2.0  # the cold poll

        runtime.set_lazy(node, lazy, False)  # eager again: it wakes the executor itself
        assert not executor._hot_lazy_idx and len(executor._hot_wait_idx) == 2
        executor.cold_period_s = 5.0
        executor._next_cold_ns = time.monotonic_ns() + 10**10
        lazy_pub.publish(Empty())
        t0 = time.monotonic()
        executor.spin_once(timeout_sec=5.0)
        assert order.count('lazy') == 5 and time.monotonic() - t0 < 2.0  # not the timeout
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()


def test_the_spinning_thread_waits_with_a_timer_slack_of_1_ns():
    """A zero-timeout rcl_wait sleeps the kernel's default 50 µs timer slack; spin()
    tightens its own thread's slack."""
    import ctypes
    import threading

    from lower_body_runtime.executor import LeanExecutor
    from rclpy.executors import ExternalShutdownException

    libc = ctypes.CDLL(None)
    libc.prctl(29, 50_000, 0, 0, 0)  # this thread: the default (another test's spin() ran here)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('slack', context=context)
    seen = []

    def tick():
        seen.append(libc.prctl(30, 0, 0, 0, 0))  # PR_GET_TIMERSLACK
        context.try_shutdown()

    node.create_timer(0.01, tick)
    executor = LeanExecutor(context=context)
    executor.add_node(node)

    def spin():
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
    thread = threading.Thread(target=spin)
    thread.start()
    thread.join(5)
    node.destroy_node()
    assert seen[:1] == [1]
    assert libc.prctl(30, 0, 0, 0, 0) == 50_000  # the other threads' are untouched


@pytest.mark.parametrize('asks,own,expected_s', [
    ((None,), None, 0.01),          # the default
    ((0.05,), None, 0.05),          # the node's
    ((0.05, 0.2), None, 0.05),      # the shortest of the nodes'
    ((0.05, None), None, 0.01),     # a node that does not ask keeps the default
    ((0.05,), 0.5, 0.5),            # set on the executor: its own
])
def test_the_cold_poll_period_is_the_nodes_if_every_node_asks(asks, own, expected_s):
    from lower_body_runtime.executor import LeanExecutor
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = LeanExecutor(context=context)
    if own is not None:
        executor.cold_period_s = own
    nodes = []
    try:
        for i, ask in enumerate(asks):
            node = Node(f'asks_{i}', context=context)
            node.cold_period_s = ask
            executor.add_node(node)
            nodes.append(node)
        executor.spin_once(timeout_sec=0.0)  # collects the entities
        assert executor._cold_period_ns == round(expected_s * 1e9)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
