"""Spinning nodes: one executor choice for the whole stack, clean exit codes."""
from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def make_executor(context=None):
    """The executor every process uses.

    SingleThreadedExecutor: rclpy 7.1's experimental EventsExecutor never fires timers here
    (measured: 0 callbacks of a 20 Hz timer in 1 s, and spin() does not return on shutdown),
    and every node relies on wall-clock timers for its watchdogs.
    """
    return rclpy.executors.SingleThreadedExecutor(context=context)


def spin_until_shutdown(*nodes: Node) -> int:
    """Spin ``nodes`` until Ctrl-C/SIGTERM or a node asks to stop; return the exit code.

    A node may set ``node.exit_code`` (int) and call ``rclpy.shutdown()`` or raise
    ``SystemExit`` to finish.
    """
    executor = make_executor()
    for node in nodes:
        executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        code = max((getattr(n, 'exit_code', 0) for n in nodes), default=0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
