"""Recorder node: every topic of the run into one rosbag2-compatible MCAP file.

Subscriptions are raw (serialized CDR bytes are written as received, no decode/encode),
with the rosbag2 MCAP profile as Jazzy's ``ros2 bag record`` writes it: ``ros2msg`` schemas
with full definitions, ``cdr`` messages, channel metadata ``offered_qos_profiles`` (the
publishers' offers, policies as strings) and ``topic_type_hash``, and a ``rosbag2`` metadata
record with ``serialized_metadata`` (version 9) that tells readers how to parse them. Topics
that appear later are picked up by a graph scan, like ``ros2 bag record -a``. Foxglove and
``ros2 bag info`` open the file.

Without tf2_msgs the transforms travel as single ``TransformStamped`` messages on
``/lower_body/tf`` and ``/lower_body/tf_static`` (docs/topics.md); each is also written on
``/tf`` (``/tf_static``) as a ``tf2_msgs/msg/TFMessage`` (:mod:`lower_body_bringup.tf_cdr`),
so Foxglove's 3D panel finds the robot's frames, the floating base's among them, where it
looks for them (docs/tooling.md).

The file survives a crash of the recorder: every chunk goes to the OS as soon as it is
complete, and a chunk is closed at most :data:`FLUSH_PERIOD_S` after its first message, so a
SIGKILL loses at most that much. Such a file has no summary; it reads linearly
(``mcap.reader.NonSeekingReader``) and ``lower_body_ros2 bag recover`` completes it.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
import time
from pathlib import Path

import yaml
from lower_body_bringup.msgdefs import message_definition
from lower_body_bringup.tf_cdr import tf_message_cdr
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_runtime import params, qos
from mcap.writer import CompressionType, Writer
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile

#: Transforms without tf2_msgs, and where the recording puts them as tf2_msgs/TFMessage too.
TF_COPIES = {topics.TF_FALLBACK: topics.TF, topics.TF_STATIC_FALLBACK: topics.TF_STATIC}
TF_MESSAGE = 'tf2_msgs/msg/TFMessage'

#: Topics subscribed from the start (so step 0 is never missed), with their types.
KNOWN_TYPES = {
    topics.JOINT_STATES: 'sensor_msgs/msg/JointState',
    topics.CLOCK: 'rosgraph_msgs/msg/Clock',
    topics.DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    topics.JOINT_TRAJECTORY: 'trajectory_msgs/msg/JointTrajectory',
}


#: The sim starts once every node of the launcher reads one of these (its start gate).
_START_GATE = (topics.JOINT_STATES, topics.TASK_JOINT_STATES)


def known_topics(joints, link_states: bool = False, ground: bool = False) -> dict[str, str]:
    """Topic -> type of everything the stack publishes for ``joints`` (``link_states``: and
    the flexible sim's link side; ``ground``: and a sim on the ground's sensors, ground truth
    and floating base)."""
    found = dict(KNOWN_TYPES)
    if link_states:
        found[topics.LINK_STATES] = 'sensor_msgs/msg/JointState'
    if ground:
        found |= {topics.IMU: 'sensor_msgs/msg/Imu',
                  topics.GROUND_TRUTH_ODOMETRY: 'nav_msgs/msg/Odometry',
                  topics.GROUND_TRUTH_PUSH: 'geometry_msgs/msg/WrenchStamped',
                  **{t: 'geometry_msgs/msg/WrenchStamped' for t in topics.FOOT_WRENCH.values()}}
        if importlib.util.find_spec('tf2_msgs') is not None:
            found[topics.TF] = TF_MESSAGE
        else:  # the sim's fallback (ground_outputs.py)
            found[topics.TF_FALLBACK] = 'geometry_msgs/msg/TransformStamped'
    for j in joints:
        found[topics.setpoint(j)] = 'trajectory_msgs/msg/JointTrajectory'
        found[topics.effort_command(j)] = 'sensor_msgs/msg/JointState'
        found[topics.state(j)] = 'std_msgs/msg/Float64MultiArray'
    return found


def _qos_for(topic: str) -> QoSProfile:
    if topic == topics.CLOCK:
        base = qos.CLOCK
    elif topic == topics.DIAGNOSTICS:
        base = qos.DIAGNOSTICS
    elif topic == topics.ROBOT_DESCRIPTION:
        return qos.LATCHED
    elif topic in (topics.TF_STATIC, topics.TF_STATIC_FALLBACK):
        return qos.tf_static(100)
    else:
        base = qos.CONTROL
    return QoSProfile(history=base.history, depth=1000, reliability=base.reliability,
                      durability=base.durability)


#: Uncompressed bytes per MCAP chunk: about 50 ms of a lockstep run of both legs (~11 MB/s),
#: 0.5 s of the right leg in real time; small enough that a crash loses little, large enough
#: for zstd to compress well.
CHUNK_SIZE_BYTES = 512 * 1024
#: Wall time after which the chunk in progress is closed and written out [s]: a crash loses at
#: most this much of a slow stream (and what the OS had not been handed: nothing, see
#: :class:`_ChunkFlushingFile`).
FLUSH_PERIOD_S = 0.25


class _ChunkFlushingFile:
    """The output file, flushed to the OS at every write. The MCAP writer writes to its
    stream only when a chunk (or a metadata record) is complete, so this hands every finished
    chunk to the kernel at once: it survives a SIGKILL of the process (not a power cut)."""

    def __init__(self, path: Path):
        self._file = open(path, 'wb')

    def write(self, data: bytes) -> int:
        n = self._file.write(data)
        self._file.flush()
        return n

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


#: rmw's RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec).
_INFINITE = (9223372036, 854775807)
#: rosbag2 metadata version whose ``offered_qos_profiles`` spell policies as strings (Jazzy).
ROSBAG2_METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'


def _duration(d) -> dict:
    ns = d.nanoseconds
    if ns <= 0 or ns >= _INFINITE[0] * 1_000_000_000 + _INFINITE[1]:
        sec, nsec = _INFINITE if ns != 0 else (0, 0)
    else:
        sec, nsec = divmod(ns, 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_dict(profile: QoSProfile) -> dict:
    """One QoS profile as rosbag2_storage encodes it (policy names as rmw's short strings)."""
    def name(policy) -> str:  # HistoryPolicy.KEEP_LAST -> 'keep_last' (rmw's short key)
        return policy.name.lower()

    return {'history': name(profile.history), 'depth': int(profile.depth),
            'reliability': name(profile.reliability), 'durability': name(profile.durability),
            'deadline': _duration(profile.deadline), 'lifespan': _duration(profile.lifespan),
            'liveliness': name(profile.liveliness),
            'liveliness_lease_duration': _duration(profile.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions)}


def qos_yaml(profiles: list[QoSProfile]) -> str:
    """``offered_qos_profiles``: the YAML list rosbag2 stores in the channel metadata."""
    return yaml.safe_dump([qos_dict(p) for p in profiles], sort_keys=False,
                          default_flow_style=False)


def bag_metadata(file_name: str, types: dict[str, str], topic_meta: dict[str, dict[str, str]],
                 counts: dict[str, int], start_ns: int, end_ns: int) -> dict:
    """rosbag2's ``BagMetadata`` (version 9, Jazzy) of one MCAP file: ``types`` topic ->
    type, ``topic_meta`` topic -> its channel metadata (``offered_qos_profiles``,
    ``topic_type_hash``) for every topic written, ``counts`` topic -> messages."""
    topics_info = [{'topic_metadata': {
        'name': t, 'type': types[t], 'serialization_format': 'cdr',
        'offered_qos_profiles': meta.get('offered_qos_profiles', ''),
        'type_description_hash': meta.get('topic_type_hash', '')},
        'message_count': counts.get(t, 0)} for t, meta in sorted(topic_meta.items())]
    total = sum(counts.get(t, 0) for t in topic_meta)
    return {'rosbag2_bagfile_information': {
        'version': ROSBAG2_METADATA_VERSION, 'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end_ns - start_ns},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': total, 'topics_with_message_count': topics_info,
        'compression_format': '', 'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name,
                   'starting_time': {'nanoseconds_since_epoch': start_ns},
                   'duration': {'nanoseconds': end_ns - start_ns},
                   'message_count': total}],
        'custom_data': {}, 'ros_distro': ROS_DISTRO}}


def rosbag2_metadata_record(metadata: dict) -> dict[str, str]:
    """The MCAP metadata record ``rosbag2`` that tells readers how to parse the file."""
    return {'serialized_metadata': yaml.safe_dump(metadata, sort_keys=False),
            'ROS_DISTRO': ROS_DISTRO}


def _message_class(datatype: str):
    pkg, _, name = datatype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


class RecorderNode(Node):
    """Writes every message of the graph to ``output`` (MCAP)."""

    def __init__(self, name: str = 'recorder', **kwargs):
        super().__init__(name, **kwargs)
        out = params.text(self, 'output', 'recording.mcap', 'MCAP file to write.')
        joints = params.string_list(self, 'joints', list(ALL_JOINTS), 'Joints of the run.')
        run_info = params.text(self, 'run_info', '{}',
                               'JSON describing the run, stored as MCAP metadata '
                               '"lower_body_run".')
        ground = params.flag(
            self, 'ground', False,
            'The sim is on the ground (base planarized or floating): record its IMU, foot '
            'wrenches, ground truth and floating base from the first step, as topics of the '
            'loop.')
        link_states = params.flag(
            self, 'link_states', False,
            'The sim\'s links are flexible: record its link side '
            f'({topics.LINK_STATES}) from the first step, as one of the loop\'s topics '
            '(subscribed at once, and awaited with them by hold_joint_states_s).')
        self.log_time_from_clock = params.flag(
            self, 'log_time_from_clock', False,
            'Stamp each message\'s log and publish time with this node\'s clock (sim time '
            'from /clock under use_sim_time, as ros2 bag record --use-sim-time) instead of '
            'the wall clock: a player\'s timeline is then the sim\'s, that of the header '
            'stamps and transforms (docs/tooling.md).')
        self.path = Path(out)
        self._run_info = run_info
        # The file is made at the first message (or at the end of a run without any), so
        # that a recorder asked only for --help overwrites nothing.
        self._stream = self._writer = None
        self._closed = False
        self._schemas: dict[str, int] = {}
        self._types: dict[str, str] = {}  # subscribed topic -> type
        self._channels: dict[str, int] = {}  # topic -> MCAP channel (from its first message)
        self._topic_meta: dict[str, dict[str, str]] = {}
        self._seq: dict[str, int] = {}
        self._first_ns = self._last_ns = None
        self.count = 0
        self.hold_s = params.number(
            self, 'hold_joint_states_s', 0.0,
            'Subscribe to /joint_states (and the task-rate copy) only once every other topic '
            'of the loop has its publisher, waiting at most this long [s, wall] (0: at once). '
            'A sim that waits for this node\'s joint-states reader (the launcher\'s, '
            'wait_for_nodes) then '
            'starts only when the recording can hear the whole loop, so no slave\'s first '
            'commands are missing from it.', minimum=0.0)
        self._holding = bool(self.hold_s)  # the start gate's topics not subscribed yet
        self._recorded: dict[str, object] = {}
        known = known_topics(joints, link_states, ground)
        for topic, datatype in known.items():
            if not (self._holding and topic in _START_GATE):
                self._subscribe(topic, datatype)
        # The loop's topics: once each has its publisher, the recording is complete (logged
        # once, so a test or a user knows when a fault can be injected and seen).
        self._awaited = sorted(t for t in known
                               if t not in (topics.JOINT_TRAJECTORY, topics.DIAGNOSTICS,
                                            topics.CLOCK))
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        #: The loop's topics without a publisher when /joint_states was subscribed (held).
        self.unheard_at_start: list[str] | None = None
        if self._holding:
            self._hold_until = time.monotonic() + self.hold_s
            self._hold_timer = self.create_timer(0.02, self._open_joint_states, clock=wall)
        self.create_timer(0.5, self._scan_graph, clock=wall)
        self._flushed_count = 0
        self.create_timer(FLUSH_PERIOD_S, self._flush, clock=wall)

    def _open_joint_states(self) -> None:
        """Subscribe to /joint_states once the rest of the loop is heard (or at the end of
        ``hold_joint_states_s``, naming what is still silent)."""
        silent = [t for t in self._awaited
                  if t != topics.JOINT_STATES and not self._recorded[t].get_publisher_count()]
        if silent and time.monotonic() < self._hold_until:
            return
        self.unheard_at_start = silent
        if silent:
            self.get_logger().warning(
                f'recorder: no publisher after {self.hold_s:.1f} s on {silent}; recording '
                '/joint_states anyway (those topics are recorded from their first match on)')
        self._hold_timer.cancel()
        self.destroy_timer(self._hold_timer)
        self._holding = False
        self._subscribe(topics.JOINT_STATES, KNOWN_TYPES[topics.JOINT_STATES])
        self._scan_graph()  # the task-rate copy too, now, not at the next scan

    def _subscribe(self, topic: str, datatype: str) -> None:
        if topic in self._types:
            return
        msg_class = _message_class(datatype)
        message_definition(datatype)  # fails here (skipped topic) if it cannot be described
        self._types[topic] = datatype
        self._seq[topic] = 0
        self._recorded[topic] = self.create_subscription(
            msg_class, topic, lambda data, t=topic: self._write(t, data), _qos_for(topic),
            raw=True)

    def _channel(self, topic: str) -> int:
        """The topic's MCAP channel, registered at its first message (by then its publishers
        are discovered) with what they offer, as ``ros2 bag record`` stores it."""
        datatype = self._types[topic]
        if datatype not in self._schemas:
            self._schemas[datatype] = self._writer.register_schema(
                name=datatype, encoding='ros2msg', data=message_definition(datatype).encode())
        pubs = self.get_publishers_info_by_topic(topic)
        offered = [p.qos_profile for p in pubs] or [_qos_for(topic)]
        type_hash = str(pubs[0].topic_type_hash) if pubs else ''
        metadata = {'offered_qos_profiles': qos_yaml(offered), 'topic_type_hash': type_hash}
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding='cdr', schema_id=self._schemas[datatype],
            metadata=metadata)
        self._topic_meta[topic] = metadata
        return self._channels[topic]

    def _open(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = _ChunkFlushingFile(self.path)
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD,
                              chunk_size=CHUNK_SIZE_BYTES)
        self._writer.start(profile='ros2', library='lower_body recorder')
        self._writer.add_metadata('lower_body_run', {'json': self._run_info})

    def _write(self, topic: str, data: bytes) -> None:
        if self._closed:
            return
        if self._stream is None:
            self._open()
        now = (self.get_clock().now().nanoseconds if self.log_time_from_clock
               else time.time_ns())
        self._add(topic, data, now)
        copy = TF_COPIES.get(topic)
        if copy is not None and self._types.get(topic) == 'geometry_msgs/msg/TransformStamped':
            if copy not in self._types:  # the recording's own /tf: no publisher has it
                self._types[copy] = TF_MESSAGE
                self._seq[copy] = 0
            if self._types[copy] == TF_MESSAGE:
                self._add(copy, tf_message_cdr(data), now)

    def _add(self, topic: str, data: bytes, now: int) -> None:
        """One message on ``topic``'s channel at log time ``now`` [ns]."""
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._channel(topic)
        self._seq[topic] += 1
        self._writer.add_message(channel_id=channel, log_time=now, publish_time=now,
                                 data=data, sequence=self._seq[topic])
        self._first_ns = self._first_ns or now
        self._last_ns = now
        self.count += 1

    def _flush(self) -> None:
        """Close the chunk in progress (written out by :class:`_ChunkFlushingFile`)."""
        if self._writer is not None and not self._closed and self.count != self._flushed_count:
            self._writer.flush()
            self._flushed_count = self.count

    def _scan_graph(self) -> None:
        if self._awaited:
            self._awaited = [t for t in self._awaited if t not in self._recorded
                             or not self._recorded[t].get_publisher_count()]
            if not self._awaited:
                self.get_logger().info('recorder: every topic of the loop has its publisher')
        for topic, types in self.get_topic_names_and_types():
            if topic not in self._types and types and topic.count('/') >= 1 and not (
                    self._holding and topic in _START_GATE):
                try:
                    self._subscribe(topic, types[0])
                except (FileNotFoundError, ImportError, AttributeError, ValueError):
                    pass  # a type we cannot describe: skip it, as rosbag2 would warn

    def bag_metadata(self) -> dict:
        """rosbag2's ``BagMetadata`` (version 9, Jazzy) of what was written."""
        return bag_metadata(self.path.name, self._types, self._topic_meta, self._seq,
                            self._first_ns or 0, self._last_ns or 0)

    def discard_outputs(self) -> None:
        """Write no file (the node was built only to list its parameters)."""
        self._closed = True

    def close(self) -> None:
        """Finish the MCAP file: rosbag2's metadata record, then summary and index."""
        if self._closed:
            return
        if self._stream is None:
            self._open()
        if self._stream is not None:
            self._writer.add_metadata('rosbag2', rosbag2_metadata_record(self.bag_metadata()))
            self._writer.finish()
            self._stream.close()
            self._stream = None
            self._closed = True
            print(f'recorder: {self.count} messages -> {self.path}', file=sys.stderr)

    def close_outputs(self) -> None:
        """The file, finished before the node's DDS teardown (runtime.teardown_deadline)."""
        self.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console entry point (``lower_body_record --ros-args -p output:=run.mcap``)."""
    from lower_body_runtime.node_process import run_node
    return run_node('lower_body_record', RecorderNode, args)


if __name__ == '__main__':
    sys.exit(main())
