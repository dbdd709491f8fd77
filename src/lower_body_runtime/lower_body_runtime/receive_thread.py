"""Raw readers whose Python callbacks run in Fast DDS's receive thread (``_rxcalls.c``).

Why: a message the node must act on at once, such as the sim's last effort
command of a lockstep step, was received by a Fast DDS thread, which then woke the node's
Python thread through rmw's wait set, which took it and ran the callback: one more
wake-up, on the loop's critical path, and the executor's wait and take on cold caches.
:class:`ReceiveThreadCallbacks` makes the callbacks rmw's on-new-message listeners: the
receive thread takes each message and calls the same callback with the same bytes, under
the GIL, at once.

It follows :class:`~lower_body_runtime.executor.LeanExecutor`'s ``receive_thread_ticks``
protocol, which keeps a node's callbacks from ever running at the same time: the executor
calls ``pause()`` before it runs any other callback of the node (``pause`` waits for a
callback under way in the receive thread), messages arriving meanwhile are queued, and
``resume()`` runs their callbacks in the executor's thread, in arrival order, before the
receive thread calls back again. Only :class:`LeanExecutor` attaches it; under any other
executor (``LOWER_BODY_EXECUTOR=single``), or where ``_rxcalls`` was not built, the
executor takes the readers as before. An exception raised by a callback in the receive
thread is raised again in the executor's thread (through a guard condition), where it
would have been raised before; from then on messages are only queued.

The node must :meth:`detach` before its readers are destroyed (and before it closes what the
callbacks use).
"""
from __future__ import annotations

from lower_body_runtime import acceleration, writers

try:
    from lower_body_runtime import _rxcalls
    _rxcalls.bind_writers(writers.api())
except ImportError:  # not built (no compiler): the executor takes the readers
    _rxcalls = None


def available() -> bool:
    """The extension is built and the process runs compiled (:mod:`.acceleration`)."""
    return _rxcalls is not None and acceleration.compiled()


class ReceiveThreadCallbacks:
    """The callbacks of ``subscriptions`` (rclpy subscriptions created with ``raw=True``, of
    ``node``) run in the receive thread once a :class:`LeanExecutor` attaches them."""

    def __init__(self, node, subscriptions):
        if _rxcalls is None:
            raise RuntimeError('lower_body_runtime._rxcalls is not built')
        self.subscriptions = tuple(subscriptions)
        if any(not s.raw for s in self.subscriptions):
            raise ValueError('ReceiveThreadCallbacks takes raw subscriptions only')
        self._calls = _rxcalls.Calls()
        self._guard = node.create_guard_condition(self._calls.raise_failure)

    @property
    def attached(self) -> bool:
        return self._calls.attached

    @property
    def counts(self) -> dict[str, int]:
        """Messages called back in the receive thread, queued while paused (then called back
        by ``resume``), dropped (a full queue), rcl errors, and whether a callback failed."""
        return dict(zip(('called', 'queued', 'dropped', 'errors', 'failed'),
                        self._calls.counts, strict=True))

    def attach(self) -> bool:
        """Register the callbacks with rmw (False where it cannot, or where a reader's writer
        set is not the compiled one: the executor takes those)."""
        allowed = tuple(writers.writers_of(s) for s in self.subscriptions)
        if any(w is not None and not writers.is_compiled(w) for w in allowed):
            return False
        return self._calls.attach(tuple(s.handle.pointer for s in self.subscriptions),
                                  tuple(s.callback for s in self.subscriptions),
                                  self._guard.handle.pointer, allowed)

    def detach(self, deliver: bool = True) -> None:
        """Unregister them (waits for a callback under way); the messages queued meanwhile
        are called back here (``deliver``), or dropped (the node is being destroyed)."""
        self._calls.detach()
        for index, raw in self._calls.take_queued():
            if deliver:
                self.subscriptions[index].callback(raw)

    def pause(self) -> None:
        self._calls.pause()

    def resume(self) -> None:
        self._calls.resume()
