"""Recordings: the rosbag2 MCAP profile, every message decodable by mcap-ros2-support, counts
per topic equal to what the nodes did, and the report from the file alone equal to the
metrics of what the slaves published live.
"""
from __future__ import annotations

import io
import re

import numpy as np
import pytest
import yaml
from lower_body_bringup import report
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py import topics
from lower_body_msgs_py.conversions import servo_state_from_msg
from lower_body_msgs_py.joints import ALL_JOINTS, leg_joints
from lower_body_tools.cli.main import main as cli_main
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.dds

RIGHT = leg_joints('right')
#: Steps of an in-process run that may still be in flight to the recorder at its end (a few
#: in a quiet run; a busy machine lets the sim run further ahead of the recorder's reader).
IN_FLIGHT = 10


class _Tap:
    """Stands in for a slave's state publisher: keeps what it publishes, then publishes."""

    def __init__(self, publisher, sink: list):
        self._publisher, self._sink = publisher, sink

    def publish(self, msg) -> None:
        if isinstance(msg, bytes):  # the slave publishes its state serialized
            msg = deserialize_message(msg, Float64MultiArray)
        self._sink.append(servo_state_from_msg(msg))
        self._publisher.publish(msg)

    def __getattr__(self, name):
        return getattr(self._publisher, name)


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """A short recorded paper run (ppd, lockstep) with every slave's published states."""
    path = tmp_path_factory.mktemp('rec') / 'recording.mcap'
    live = {j: [] for j in RIGHT}

    def started(_context, nodes):
        for j in RIGHT:
            node = nodes[f'{j}_slave']
            node.loop.publish_state = _Tap(node.pub_state, live[j]).publish
            if hasattr(node._tick_callback, 'set_state_template'):  # the C tick's own
                node._tick_callback.set_state_template(None)  # publish would pass the tap

    spec = StackSpec(duration_s=0.25, settle_s=0.05, record=str(path))
    nodes = run_inprocess(spec, timeout_s=120, started=started)
    assert nodes['master'].exit_code == 0
    return spec, nodes, path, live


def _summary(path):
    with open(path, 'rb') as f:
        reader = make_reader(f)
        return reader.get_header(), reader.get_summary(), list(reader.iter_metadata())


def test_rosbag2_profile_schemas_and_qos_metadata(run):
    _spec, _nodes, path, _live = run
    header, summary, metadata = _summary(path)
    assert header.profile == 'ros2'
    for schema in summary.schemas.values():
        assert schema.encoding == 'ros2msg' and re.fullmatch(r'\w+/msg/\w+', schema.name)
    by_topic = {c.topic: c for c in summary.channels.values()}
    js_schema = summary.schemas[by_topic[topics.JOINT_STATES].schema_id].data.decode()
    assert ('=' * 80 + '\nMSG: std_msgs/Header\n') in js_schema  # full nested definitions
    assert 'MSG: builtin_interfaces/Time' in js_schema
    for channel in by_topic.values():
        assert channel.message_encoding == 'cdr'
        offered = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert isinstance(offered, list) and offered
        assert list(offered[0]) == ['history', 'depth', 'reliability', 'durability', 'deadline',
                                    'lifespan', 'liveliness', 'liveliness_lease_duration',
                                    'avoid_ros_namespace_conventions']
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    qos_of = {t: yaml.safe_load(c.metadata['offered_qos_profiles'])[0]
              for t, c in by_topic.items()}
    assert qos_of[topics.JOINT_STATES]['reliability'] == 'reliable'
    assert qos_of[topics.CLOCK]['reliability'] == 'best_effort'
    assert qos_of[topics.JOINT_STATES]['durability'] == 'volatile'
    assert qos_of[topics.JOINT_STATES]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    bag = [m for m in metadata if m.name == 'rosbag2']
    assert len(bag) == 1
    info = yaml.safe_load(bag[0].metadata['serialized_metadata'])['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    stats = summary.statistics
    assert counts == {summary.channels[c].topic: n
                      for c, n in stats.channel_message_counts.items()}
    assert info['message_count'] == stats.message_count


def test_every_message_decodes_and_counts_match_the_run(run):
    spec, nodes, path, _live = run
    decoded: dict[str, list] = {}
    for m in read_ros2_messages(str(path)):
        decoded.setdefault(m.channel.topic, []).append(m.ros_msg)
    _header, summary, _meta = _summary(path)
    assert {t: len(v) for t, v in decoded.items()} == {
        summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    sim = nodes['lower_body_sim']
    stamps = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for m in decoded[topics.JOINT_STATES]}
    # Steps 0..N each published (re-sends share a stamp). The master ends the run in the
    # middle of an executor pass, and in one process the slaves tick in the sim's own
    # publish (their receive thread is the publisher's: intraprocess delivery), so the sim
    # can take a few steps in the pass that ends the run before the recorder's reader is
    # served: the last IN_FLIGHT steps may be missing, never one before them.
    recorded = len(stamps)
    assert stamps == {k * 1_000_000 for k in range(recorded)}
    assert sim.step - IN_FLIGHT <= recorded <= sim.step + 1
    timing = report.read_recording(path).timing  # the report's Timing, from the file alone
    assert timing.steps == recorded and timing.sim_s == pytest.approx((recorded - 1) * 1e-3)
    assert timing.sim_values['clock_mode'] == 'lockstep' and timing.wall_s > 0
    assert all(list(m.name) == list(ALL_JOINTS) for m in decoded[topics.JOINT_STATES])
    clock_ns = {m.clock.sec * 10**9 + m.clock.nanosec for m in decoded[topics.CLOCK]}
    last_clock = max(clock_ns)  # /clock every 10 steps, the last possibly in flight
    assert clock_ns == set(range(0, last_clock + 1, 10_000_000))
    assert (sim.step - 10 - IN_FLIGHT) * 1_000_000 <= last_clock <= sim.step * 1_000_000
    for j in spec.joints:
        ticks = nodes[f'{j}_slave'].ticks
        states = {m.data[0] for m in decoded[topics.state(j)]}
        assert ticks - IN_FLIGHT <= len(states) <= ticks  # the last in flight, as above
        assert len(decoded[topics.effort_command(j)]) >= ticks - IN_FLIGHT
        assert all(list(m.joint_names) == [j] for m in decoded[topics.setpoint(j)])
    assert any(s.status for s in decoded[topics.DIAGNOSTICS])


def test_report_from_the_recording_equals_the_live_metrics(run, tmp_path):
    spec, _nodes, path, live = run
    recording = report.read_recording(path)
    from_file = {m.joint: m for m in report.metrics(recording)}
    t_end = spec.duration_s
    for j in spec.joints:
        # every state the slave published, but the last if it was in flight at the end
        last_ns = round(recording.joints[j].t_s[-1] * 1e9)
        rows = sorted({s.stamp_ns: s for s in live[j] if s.stamp_ns <= last_ns}.values(),
                      key=lambda s: s.stamp_ns)
        series = report.JointSeries(
            np.array([s.stamp_ns * 1e-9 for s in rows]),
            np.array([s.position_rad for s in rows]), np.array([s.error_rad for s in rows]),
            np.array([s.effort_nm for s in rows]), np.array([s.current_a for s in rows]),
            np.array([s.voltage_v for s in rows]), np.array([s.saturated for s in rows]))
        assert report.joint_metrics(j, series, t_end) == from_file[j]
    out = tmp_path / 'report'
    assert cli_main(['bag', 'report', str(path), '--out', str(out)]) == 0
    text = (out / 'report.md').read_text()
    for j in spec.joints:
        assert f'| {j} |' in text and f'{from_file[j].rms_error_rad:.2e}' in text
    assert {p.name for p in out.glob('*.png')} == {'positions.png', 'errors.png', 'torques.png'}


def test_bag_info_prints_like_ros2_bag_info(run):
    _spec, _nodes, path, _live = run
    out = io.StringIO()
    assert cli_main(['bag', 'info', str(path)], out=out) == 0
    text = out.getvalue()
    _header, summary, _meta = _summary(path)
    st = summary.statistics
    assert f'Messages:          {st.message_count}\n' in text
    assert 'ROS Distro:        jazzy' in text
    duration = (st.message_end_time - st.message_start_time) / 1e9
    assert re.search(r'Duration:\s+([0-9.]+)s', text).group(1) == f'{duration:.9f}'
    for cid, n in st.channel_message_counts.items():
        ch = summary.channels[cid]
        assert (f'Topic: {ch.topic} | Type: {summary.schemas[ch.schema_id].name} | Count: {n} '
                '| Serialization Format: cdr') in text


def test_a_recording_cut_short_still_reads_up_to_the_cut(run, tmp_path):
    """A recorder killed before it wrote the summary leaves a file without footer: the report
    readers fall back to reading it sequentially, keep the run metadata and return a prefix
    of what the complete file holds (never an exception)."""
    from lower_body_bringup.report import read_joint_states, read_recording

    _spec, _nodes, path, _live = run
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) * 9 // 10])
    t_full, q_full, _v, _n = read_joint_states(path)
    t_cut, q_cut, _v, _n = read_joint_states(cut)
    assert len(t_cut) <= len(t_full)
    assert np.array_equal(q_cut, q_full[:len(t_cut)])
    assert read_recording(cut).run == read_recording(path).run
