"""Spinning nodes: one executor choice for the whole stack, clean exit codes."""
from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def make_executor():
    """The executor every process uses: rclpy's EventsExecutor (lower per-message overhead
    than the wait-set based executors), falling back to SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # pragma: no cover - older rclpy
        return rclpy.executors.SingleThreadedExecutor()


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
