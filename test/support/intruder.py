"""A foreign participant for the sender-check tests: a plain rclpy node of another name
that publishes forged, correctly stamped loop messages (effort commands, set-points,
joint states) at about 1 kHz, and watches what the sim really publishes."""
from __future__ import annotations

import threading
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_runtime import qos
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

#: The mark of the forged joint states (the sim's frame_id is empty).
FORGED = 'forged'


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class Intruder:
    """Forged messages on the topics of ``attacks`` (a set of 'effort', 'setpoint',
    'states'): ``effort_nm`` on ``effort_joint``'s command topic, a set-point ``offset_rad``
    away from the held position to ``setpoint_joint``'s slave, and joint states
    ``offset_rad`` off the real ones on /joint_states and /lower_body/task_joint_states.
    Each stamped as the sim's newest step would be answered (effort: that step;
    set-point and states: the next step)."""

    def __init__(self, context, clock_mode: str, effort_joint: str, setpoint_joint: str,
                 effort_nm: float = 1e6, offset_rad: float = 1.0):
        self.node = rclpy.create_node('intruder', context=context)
        self.effort_joint, self.setpoint_joint = effort_joint, setpoint_joint
        self.effort_nm, self.offset = effort_nm, offset_rad
        lockstep = clock_mode == 'lockstep'
        lease = qos.default_lease_s(clock_mode)
        n = self.node
        self.pubs = {
            'effort': n.create_publisher(JointState, topics.effort_command(effort_joint),
                                         qos.CONTROL),
            'setpoint': n.create_publisher(JointTrajectory, topics.setpoint(setpoint_joint),
                                           qos.setpoint_writer(lease, lockstep)),
            'states': n.create_publisher(JointState, topics.JOINT_STATES, qos.CONTROL),
            'task_states': n.create_publisher(JointState, topics.TASK_JOINT_STATES,
                                              qos.CONTROL)}
        self.rows: list[tuple[float, int, np.ndarray]] = []  # (wall, stamp ns, q) of the sim
        self.status: dict[str, dict[str, str]] = {}  # the newest /diagnostics per name
        n.create_subscription(JointState, topics.JOINT_STATES, self._on_states, qos.CONTROL)
        n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics,
                              qos.DIAGNOSTICS)
        self.attacks: set[str] = set()
        self.sent = 0
        self.started_at: float | None = None
        self._executor = SingleThreadedExecutor(context=context)
        self._executor.add_node(n)
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._spin, daemon=True),
                         threading.Thread(target=self._publish, daemon=True)]
        for t in self._threads:
            t.start()

    def gid(self, kind: str) -> str:
        """The hex GID of this node's writer of ``kind``, as the graph gives it."""
        topic = self.pubs[kind].topic_name
        for info in self.node.get_publishers_info_by_topic(topic):
            if info.node_name == 'intruder':
                return bytes(info.endpoint_gid).hex()
        raise LookupError(topic)

    def attack(self, *kinds: str) -> None:
        self.started_at = time.monotonic()
        self.attacks = set(kinds)

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(5)
        self._executor.shutdown()
        self.node.destroy_node()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - the context went down under the test
                return

    def _on_states(self, msg: JointState) -> None:
        if msg.header.frame_id != FORGED:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self.rows.append((time.monotonic(), stamp, np.array(msg.position)))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            self.status[s.name] = {kv.key: kv.value for kv in s.values} | {
                '_level': str(int.from_bytes(s.level, 'little') if isinstance(s.level, bytes)
                              else s.level)}

    def _publish(self) -> None:
        """1 kHz on average: the rounds a late wake-up missed are sent at once."""
        due = None
        while not self._stop.is_set():
            time.sleep(0.0005)
            if not self.attacks or not self.rows:
                continue
            now = time.monotonic()
            due = now if due is None else due
            while due <= now:
                _, stamp, q = self.rows[-1]
                try:
                    self._forge(stamp, q)
                except Exception:  # noqa: BLE001 - destroyed under the test
                    return
                self.sent += 1
                due += 0.001

    def _forge(self, stamp: int, q: np.ndarray) -> None:
        nxt = stamp + 1_000_000
        if 'effort' in self.attacks:
            msg = JointState(name=[self.effort_joint], effort=[self.effort_nm])
            msg.header.stamp = _stamp(stamp)
            self.pubs['effort'].publish(msg)
        if 'setpoint' in self.attacks:
            i = ALL_JOINTS.index(self.setpoint_joint)
            msg = JointTrajectory(joint_names=[self.setpoint_joint], points=[
                JointTrajectoryPoint(positions=[q[i] + self.offset], velocities=[0.0],
                                     accelerations=[0.0], effort=[0.0],
                                     time_from_start=Duration(nanosec=100_000_000))])
            msg.header.stamp = _stamp(nxt)
            self.pubs['setpoint'].publish(msg)
        if 'states' in self.attacks:
            msg = JointState(name=list(ALL_JOINTS), position=list(q + self.offset),
                             velocity=[0.0] * len(q), effort=[0.0] * len(q))
            msg.header.stamp, msg.header.frame_id = _stamp(nxt), FORGED
            self.pubs['states'].publish(msg)
            self.pubs['task_states'].publish(msg)

    def excursion_deg(self, since: float) -> dict[str, float]:
        """Each joint's largest distance [deg] from where it was at ``since`` (the sim's
        states received after it)."""
        rows = [(w, q) for w, _s, q in self.rows]
        before = [q for w, q in rows if w < since]
        after = np.array([q for w, q in rows if w >= since])
        q0 = before[-1]
        return dict(zip(ALL_JOINTS, np.degrees(np.max(np.abs(after - q0), axis=0)),
                        strict=True))
