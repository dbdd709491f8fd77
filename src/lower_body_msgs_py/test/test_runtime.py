"""A node process ends cleanly however its stop signal lands (no traceback, its exit code)."""
from __future__ import annotations

import signal

import rclpy
from lower_body_msgs_py.runtime import spin_until_shutdown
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
    from lower_body_msgs_py import runtime
    saved, sigint = runtime.make_executor, signal.getsignal(signal.SIGINT)
    runtime.make_executor = lambda: runtime.LeanExecutor(context=context)
    try:
        assert spin_until_shutdown(node) == 3
    finally:
        runtime.make_executor = saved
        signal.signal(signal.SIGINT, sigint)  # the clean-up ignores SIGINT from then on
    assert node.destroyed == 1      # destroyed once, not twice
