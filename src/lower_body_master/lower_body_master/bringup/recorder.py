"""Recorder node: every topic of the run into one rosbag2-compatible MCAP file.

Subscriptions are raw (serialized CDR bytes are written as received, no decode/encode),
with the rosbag2 MCAP profile: ``ros2msg`` schemas with full definitions, ``cdr`` messages,
``offered_qos_profiles`` channel metadata. Topics that appear later are picked up by a
graph scan, like ``ros2 bag record -a``. Foxglove and ``ros2 bag info`` open the file.
"""
from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path

import rclpy
from mcap.writer import CompressionType, Writer
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile

from lower_body_msgs_py import params, qos, topics
from lower_body_msgs_py.joints import ALL_JOINTS

from .msgdefs import message_definition

#: Topics subscribed from the start (so step 0 is never missed), with their types.
KNOWN_TYPES = {
    topics.JOINT_STATES: 'sensor_msgs/msg/JointState',
    topics.CLOCK: 'rosgraph_msgs/msg/Clock',
    topics.DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    topics.JOINT_TRAJECTORY: 'trajectory_msgs/msg/JointTrajectory',
}


def known_topics(joints) -> dict[str, str]:
    """Topic -> type of everything the stack publishes for ``joints``."""
    found = dict(KNOWN_TYPES)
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
    else:
        base = qos.CONTROL
    return QoSProfile(history=base.history, depth=1000, reliability=base.reliability,
                      durability=base.durability)


def _qos_yaml(profile: QoSProfile) -> str:
    return (f'- history: {int(profile.history)}\n  depth: {profile.depth}\n'
            f'  reliability: {int(profile.reliability)}\n  durability: {int(profile.durability)}\n'
            '  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n'
            '  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n'
            f'  liveliness: {int(profile.liveliness)}\n'
            '  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n'
            '  avoid_ros_namespace_conventions: false\n')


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
        self.path = Path(out)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = open(self.path, 'wb')
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
        self._writer.start(profile='ros2', library='lower_body recorder')
        self._writer.add_metadata('lower_body_run', {'json': run_info})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.count = 0
        for topic, datatype in known_topics(joints).items():
            self._subscribe(topic, datatype)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.5, self._scan_graph, clock=wall)

    def _subscribe(self, topic: str, datatype: str) -> None:
        if topic in self._channels:
            return
        if datatype not in self._schemas:
            self._schemas[datatype] = self._writer.register_schema(
                name=datatype, encoding='ros2msg',
                data=message_definition(datatype).encode())
        profile = _qos_for(topic)
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding='cdr', schema_id=self._schemas[datatype],
            metadata={'offered_qos_profiles': _qos_yaml(profile)})
        self._seq[topic] = 0
        channel = self._channels[topic]
        self.create_subscription(_message_class(datatype), topic,
                                 lambda data, t=topic, c=channel: self._write(t, c, data),
                                 profile, raw=True)

    def _write(self, topic: str, channel: int, data: bytes) -> None:
        now = time.time_ns()
        self._seq[topic] += 1
        self._writer.add_message(channel_id=channel, log_time=now, publish_time=now,
                                 data=data, sequence=self._seq[topic])
        self.count += 1

    def _scan_graph(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic not in self._channels and types and topic.count('/') >= 1:
                try:
                    self._subscribe(topic, types[0])
                except (FileNotFoundError, ImportError, AttributeError, ValueError):
                    pass  # a type we cannot describe: skip it, as rosbag2 would warn

    def close(self) -> None:
        """Finish the MCAP file (summary, index)."""
        if self._stream is not None:
            self._writer.finish()
            self._stream.close()
            self._stream = None

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console entry point (``lower_body_record --ros-args -p output:=run.mcap``)."""
    rclpy.init(args=args)
    node = RecorderNode()
    from lower_body_msgs_py.runtime import spin_until_shutdown
    code = spin_until_shutdown(node)
    print(f'recorder: {node.count} messages -> {node.path}', file=sys.stderr)
    return code


if __name__ == '__main__':
    sys.exit(main())
