"""A foreign writer flooding a joint's effort-command topic, for the bench's sender-check
A/B (``bench_flood_ab``): ``python -m lower_body_tools.bench.flood --hz 10000``.

A plain rclpy node of its own name (``flood``), in a process of its own, publishing
``effort: 1e6`` stamped with the sim's newest step at ``--hz`` on average (the publishes a
late wake-up missed are sent at once), until it is stopped. The sim drops every sample at
the take (``lower_body_runtime.senders``); the bench measures what that costs the loop.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time

from lower_body_msgs_py import topics


def start(hz: int, joint: str = 'right_knee_pitch') -> subprocess.Popen:
    """The flood as a child process (stop it with ``terminate()``)."""
    return subprocess.Popen([sys.executable, '-m', 'lower_body_tools.bench.flood',
                             '--hz', str(hz), '--joint', joint],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from lower_body_msgs_py.cdr import header_stamp_ns_from_cdr
    from lower_body_runtime import qos
    from rclpy.executors import ExternalShutdownException
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--hz', type=float, default=10000.0)
    parser.add_argument('--joint', default='right_knee_pitch')
    args = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node('flood')
    pub = node.create_publisher(JointState, topics.effort_command(args.joint), qos.CONTROL)
    newest = [0]

    def on_states(raw: bytes) -> None:  # the stamp alone, read from the bytes
        newest[0] = header_stamp_ns_from_cdr(raw)

    node.create_subscription(JointState, topics.JOINT_STATES, on_states, qos.LOOP_READER,
                             raw=True)
    # Published as bytes, serialized once per new stamp: the flood's own CPU kept small, so
    # that the bench sees the receiving side's cost rather than the flooder's.
    msg = JointState(name=[args.joint], effort=[1e6])
    stamped, wire = -1, b''
    period, due = 1.0 / args.hz, time.monotonic()
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0)
            if newest[0] != stamped:
                stamped = newest[0]
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamped, 1_000_000_000)
                wire = serialize_message(msg)
            now = time.monotonic()
            while due <= now:
                pub.publish(wire)
                due += period
            time.sleep(max(0.0, due - time.monotonic()))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0


if __name__ == '__main__':
    sys.exit(main())
