"""Spinning nodes: one executor choice for the whole stack, clean exit codes."""
from __future__ import annotations

import os
import time
from contextlib import ExitStack

import rclpy
import rclpy.executors
from lower_body_runtime import acceleration, writers

# rclpy's error of a failed rcl call: it is only exposed by rclpy's private binding, so the
# rest of the stack imports it from here.
from rclpy._rclpy_pybind11 import RCLError
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

try:  # the hot wait over rcl's C API (_rclhot.c), built by setup.py where a compiler is
    from lower_body_runtime import _rclhot
    _rclhot.set_error_type(RCLError)
    _rclhot.bind_writers(writers.api())
except ImportError:
    _rclhot = None


def hot_path() -> str:
    """Which hot wait :class:`LeanExecutor` runs: ``rcl`` (over rcl's C API, where
    ``_rclhot`` was built and the process runs compiled) or ``python`` (rclpy's binding)."""
    if _rclhot is None or not acceleration.compiled():
        return 'python'
    return 'rcl'


#: Environment variable choosing the executor: ``lean`` (default) or ``single`` (rclpy's
#: SingleThreadedExecutor, for comparison).
EXECUTOR_ENV = 'LOWER_BODY_EXECUTOR'


_UNREADABLE = object()


class _EntitiesChanged(Exception):
    """A callback created or destroyed an entity: the wake-up ends (LeanExecutor)."""


class ServeFlags:
    """What ends ``_rclhot.serve``'s loop: the reference of its typed twin
    ``_rclhot.ServeFlags``, which the executor holds where the extension was built."""

    __slots__ = ('shutdown', 'stop')

    def __init__(self):
        self.shutdown = False
        self.stop = False


def _serve_flags():
    return ServeFlags() if _rclhot is None else _rclhot.ServeFlags()


class LeanExecutor(rclpy.executors.Executor):
    """A single-threaded executor with a short path per wake-up.

    rclpy's SingleThreadedExecutor rebuilds its wait set and wraps every callback in a Task
    and a coroutine, and triggers its guard condition twice per callback, so each callback
    costs an extra empty wake-up. This one keeps the entity lists until a node adds or
    removes one (rclpy wakes the executor's guard condition then) and runs every ready
    callback in place: timers, then subscriptions (each drained), services, clients, guard
    conditions and waitables (QoS event handlers). Coroutine tasks (``create_task``, futures
    of service clients) are handed to the stock implementation. Single-threaded, so callback
    groups never exclude anything.

    Hot, cold and slow entities: a node has a few subscriptions and timers that carry its
    loop, and many entities that rarely fire: a dozen parameter and lifecycle services,
    clients, and QoS event handlers, each a Python object visited twice per wake. The
    blocking wait holds only subscriptions, timers and guard conditions. Services, clients
    and the event handlers a node asked for (liveliness) are polled with a zero-timeout wait
    every :attr:`cold_period_s` of wall time, so a request, a lifecycle transition or a
    liveliness change is served within that period. rclpy also gives every publisher and
    subscription two default handlers that only log an incompatible QoS or type (14 of a
    slave's 15); they are polled every :attr:`slow_period_s`.

    The context is checked only when a guard condition fired: rclpy wakes the executor's
    guard at shutdown, and ``Context.ok`` (a lock and a call) is too costly to ask at every
    wake.
    """

    #: Longest wait for a service, client or requested QoS event [s]. A node may ask for a
    #: longer one (its ``cold_period_s``); the executor uses it if every node it spins asks,
    #: the shortest of theirs, unless this attribute was set on the executor itself.
    cold_period_s = 0.01
    #: Longest wait for rclpy's default QoS event handlers (warnings only) [s].
    slow_period_s = 1.0

    # rclpy's Executor sets _is_shutdown; ours sets _stop_serving: both live in the flags
    # that _rclhot.serve reads.
    @property
    def _is_shutdown(self) -> bool:
        return self._flags().shutdown

    @_is_shutdown.setter
    def _is_shutdown(self, value: bool) -> None:
        self._flags().shutdown = bool(value)

    @property
    def _stop_serving(self) -> bool:
        return self._flags().stop

    @_stop_serving.setter
    def _stop_serving(self, value: bool) -> None:
        self._flags().stop = bool(value)

    def _flags(self):
        flags = self.__dict__.get('_serve_flags')
        if flags is None:  # rclpy's __init__ sets _is_shutdown before ours runs
            flags = self.__dict__['_serve_flags'] = _serve_flags()
        return flags

    def __init__(self, *, context=None):
        super().__init__(context=context)
        self._serve_flags = self._flags()
        self._lists = None
        self._entities_changed = False
        self._next_cold_ns = 0
        self._next_slow_ns = 0
        self._hot_path_rcl = hot_path() == 'rcl'
        self._lazy: set = set()  # subscriptions kept out of the blocking wait (set_lazy)
        self._serving = False  # in spin(): hot waits served in C (_wake_hot_rcl)
        # Set when the hot wait's entities change (wake(), set_lazy()): _rclhot.serve then
        # returns to Python, which waits on the new ones (its flags: _ServeFlags).
        self._stop_serving = False
        # Readers a node ticks in Fast DDS's receive thread (receive_thread_ticks): out of
        # every wait and take here; paused while Python runs callbacks (_pause_receivers).
        self._receivers: tuple = ()

    def _collect(self) -> None:
        subs, timers, services, clients, guards, waitables = [], [], [], [], [], []
        detached = {s for r in self._attach_receivers() for s in r.subscriptions}
        for node in self.get_nodes():
            subs += [s for s in node.subscriptions if s not in detached]
            timers += node.timers
            services += node.services
            clients += node.clients
            guards += [g for g in node.guards if g.callback is not None]
            waitables += node.waitables
        requested = [w for w in waitables if not _is_default_event_handler(w)]
        self._lists = (subs, timers, services, clients, guards, requested)
        asked = [getattr(node, 'cold_period_s', None) for node in self.get_nodes()]
        self._cold_period_ns = round(1e9 * (
            min(asked) if 'cold_period_s' not in self.__dict__ and asked and None not in asked
            else self.cold_period_s))
        self._all_waitables = waitables
        self._by_ptr = {e.handle.pointer: e for e in subs + timers + services + clients + guards}
        handle = self._context.handle
        self._hot_ws = _rclpy.WaitSet(len(subs), len(guards) + 2, len(timers), 0, 0, 0, handle)
        # The hot wait's entities, resolved once: handles, and per subscription what its
        # take needs (a wake-up then runs no property and no attribute lookup of rclpy's).
        self._hot_subs = [(s.handle, s.msg_type, s.raw, s.callback,
                           s._callback_type is Subscription.CallbackType.WithMessageInfo)
                          for s in subs]
        self._hot_timers = [(t.handle, t.callback) for t in timers]
        self._hot_guards = [g.handle for g in guards] + [self._guard.handle,
                                                         self._sigint_gc.handle]
        # What rclpy's binding reports ready (pointers), as indices into the lists above.
        self._hot_index = {entry[0].pointer: i
                           for entries in (self._hot_subs, self._hot_timers)
                           for i, entry in enumerate(entries)}
        self._hot_guard_index = {h.pointer: i for i, h in enumerate(self._hot_guards)}
        # The same as rcl pointers, for the C path (_rclhot.wait returns indices into them).
        self._hot_ws_ptr = self._hot_ws.pointer
        self._hot_sub_ptrs = tuple(entry[0].pointer for entry in self._hot_subs)
        self._hot_timer_ptrs = tuple(entry[0].pointer for entry in self._hot_timers)
        self._hot_guard_ptrs = tuple(h.pointer for h in self._hot_guards)
        self._guard_index = len(self._hot_guards) - 2
        # The writers each reader takes from (writers.restrict; None: anyone), checked at
        # every take: in C where the set is the compiled one, else writers.take_checked.
        self._hot_writers = tuple(writers.writers_of(s) for s in subs)
        self._hot_sub_objects = tuple(subs)  # what writers.take_checked takes from
        # A subscription of bytes and no message info is taken by _rclhot.take (rclpy's
        # take builds a dict of message-info timestamps per message and throws it away).
        self._hot_raw_takes = tuple(entry[2] and not entry[4]
                                    and (w is None or writers.is_compiled(w))
                                    for entry, w in zip(self._hot_subs, self._hot_writers))
        self._arrange_lazy(subs)
        # The cold tier in C, where every requested waitable is a QoS event handler (rclpy
        # 7.1's EventHandler, its rcl event a private attribute) and the C path is on.
        event_handles = [getattr(w, '_EventHandler__event', None) for w in requested]
        self._cold_rcl = None
        if (self._hot_path_rcl and (services or clients or requested)
                and all(isinstance(w, EventHandler) for w in requested)
                and None not in event_handles):
            self._cold_rcl_ws = _rclpy.WaitSet(0, 0, 0, len(clients), len(services),
                                               len(requested), handle)
            self._cold_rcl = (self._cold_rcl_ws.pointer,
                              tuple(x.handle.pointer for x in services),
                              tuple(x.handle.pointer for x in clients),
                              tuple(e.pointer for e in event_handles))
            self._cold_entities = (services, clients, requested)
        # Sized once for the waitables' entities too (a QoS event handler's count is fixed).
        self._cold_ws, self._full_ws = (
            self._wait_set(subs, timers, services, clients, guards, ws, handle)
            for ws in (requested, waitables))

    def _attach_receivers(self) -> tuple:
        """Attach the receive-thread ticks of the nodes spun here (``node.receive_thread_ticks``,
        e.g. a slave's /joint_states tick, ``joint_slave.fast_tick.ReceiveThreadTick``);
        detach those of nodes no longer here. The attached ones, whose readers this
        executor then neither waits on nor takes from.

        Protocol: ``subscriptions`` (the rclpy subscriptions it takes from), ``attach()``
        (False: it cannot, the executor serves the reader as any other), ``detach()``,
        ``pause()`` before the executor runs a callback of the node, ``resume()`` after."""
        wanted = [r for node in self.get_nodes()
                  for r in getattr(node, 'receive_thread_ticks', ())]
        for r in self._receivers:
            if r not in wanted:
                r.detach()
        self._receivers = tuple(r for r in wanted if r.attach())
        return self._receivers

    def _pause_receivers(self) -> None:
        """Python is about to run callbacks: the receive threads stop ticking and the ticks
        they took are written to their nodes (every callback sees the node's real state)."""
        for r in self._receivers:
            r.pause()

    def _resume_receivers(self) -> None:
        """Before the next wait: the receive threads tick again where their node is nominal."""
        for r in self._receivers:
            r.resume()

    def _detach_receivers(self) -> None:
        for r in self._receivers:
            r.detach()
        self._receivers = ()

    def remove_node(self, node) -> None:
        ticks = getattr(node, 'receive_thread_ticks', ())
        for r in ticks:
            r.detach()
        self._receivers = tuple(r for r in self._receivers if r not in ticks)
        super().remove_node(node)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        self._detach_receivers()
        return super().shutdown(timeout_sec)

    def set_lazy(self, subscription, lazy: bool) -> None:
        """Keep ``subscription`` out of the blocking wait (``lazy``), or put it back.

        A lazy reader never wakes the executor by itself: its messages are taken, and its
        callback run, whenever a wait ends (woken by anything else, before that one's
        callbacks, or timed out: at the latest at the next cold poll, :attr:`cold_period_s`).
        For a reader whose messages matter only at the next tick of another one: a slave's
        set-points, which the master sends periods ahead, each woke the slave (a Fast DDS
        thread and the Python thread) only to be filed. Rclpy's stock executor ignores this; the
        callbacks are the same either way, only when they run differs.
        """
        if lazy:
            self._lazy.add(subscription)
        else:
            self._lazy.discard(subscription)
        if self._lists is not None:
            self._arrange_lazy(self._lists[0])
        self._stop_serving = True

    def _arrange_lazy(self, subs) -> None:
        """The hot wait's subscriptions without the lazy ones, and the lazy ones' indices."""
        self._hot_lazy_idx = tuple(i for i, s in enumerate(subs) if s in self._lazy)
        self._hot_wait_idx = tuple(i for i in range(len(subs)) if i not in self._hot_lazy_idx)
        self._hot_wait_ptrs = tuple(self._hot_sub_ptrs[i] for i in self._hot_wait_idx)
        # For _rclhot.serve: the callback of each waited reader of bytes (None: Python
        # takes), and the lazy readers, which it serves only if all take bytes.
        self._serve_callbacks = tuple(self._hot_subs[i][3] if self._hot_raw_takes[i] else None
                                      for i in self._hot_wait_idx)
        # (to C only the compiled sets: Python takes where the set is the Python twin)
        self._serve_writers = tuple(self._hot_writers[i] if self._hot_raw_takes[i] else None
                                    for i in self._hot_wait_idx)
        raw_lazy = all(self._hot_raw_takes[i] for i in self._hot_lazy_idx)
        self._serve_lazy_args = ((tuple(self._hot_sub_ptrs[i] for i in self._hot_lazy_idx),
                                  tuple(self._hot_subs[i][3] for i in self._hot_lazy_idx),
                                  self._serve_writers,
                                  tuple(self._hot_writers[i] for i in self._hot_lazy_idx))
                                 if raw_lazy else None)

    def _serve_lazy(self) -> None:
        """Take every message the lazy readers hold and run their callbacks."""
        for i in self._hot_lazy_idx:
            while self._serve_one(i):
                pass

    def _serve_one(self, i: int) -> bool:
        """Take one message of hot subscription ``i`` and run its callback (False: none);
        bytes through ``_rclhot.take`` on the C path."""
        handle, msg_type, raw, callback, with_info = self._hot_subs[i]
        if self._hot_path_rcl and self._hot_raw_takes[i]:
            msg = _rclhot.take(self._hot_sub_ptrs[i], self._hot_writers[i])
            if msg is None:
                return False
            callback(msg)
        else:
            allowed = self._hot_writers[i]
            taken = (handle.take_message(msg_type, raw) if allowed is None
                     else writers.take_checked(self._hot_sub_objects[i], allowed))
            if taken is None:
                return False
            if with_info:
                callback(*taken)
            else:
                callback(taken[0])
        self._end_if_entities_changed()
        return True

    @staticmethod
    def _wait_set(subs, timers, services, clients, guards, waitables, handle):
        count = NumberOfEntities(len(subs), len(guards) + 2, len(timers), len(clients),
                                 len(services))
        for w in waitables:
            count += w.get_num_entities()
        return _rclpy.WaitSet(count.num_subscriptions, count.num_guard_conditions,
                              count.num_timers, count.num_clients, count.num_services,
                              count.num_events, handle)

    def wake(self) -> None:
        """rclpy calls this when a node creates or destroys an entity (and its guard shows it
        only after the next wait). The lists are collected again before that wait: a reader
        destroyed by a callback (e.g. a replaced heartbeat reader) would stay in them, and
        the next wake-up raise InvalidHandle or, for a subscription, RCLError
        "subscription argument is null" at every wake."""
        self._entities_changed = True
        self._stop_serving = True
        super().wake()

    def spin_once(self, timeout_sec: float | None = None) -> None:
        if self._tasks:  # coroutines and futures: the stock path
            self._pause_receivers()
            try:
                rclpy.executors.SingleThreadedExecutor._spin_once_impl(self, timeout_sec)
            except RCLError:
                if self._context.ok():
                    raise
                raise ExternalShutdownException() from None  # shut down mid-wait, as below
            finally:
                self._resume_receivers()
            return
        self._stop_serving = False
        if self._lists is None or self._entities_changed:
            self._entities_changed = False
            self._collect()
        now = time.monotonic_ns()
        if now >= self._next_cold_ns:
            self._next_cold_ns = now + self._cold_period_ns
            self._pause_receivers()  # the polls do not block: paused for all of it
            try:
                if now >= self._next_slow_ns:
                    self._next_slow_ns = now + round(self.slow_period_s * 1e9)
                    self._wake(self._full_ws, True, 0, self._all_waitables)
                elif self._cold_rcl is not None:
                    self._poll_cold_rcl()
                else:
                    self._wake(self._cold_ws, True, 0)
            finally:
                self._resume_receivers()
            return
        timeout_ns = self._next_cold_ns - now
        if timeout_sec is not None and timeout_sec >= 0:
            timeout_ns = min(timeout_ns, timeout_sec_to_nsec(timeout_sec))
        self._wake_hot(timeout_ns)

    def spin(self) -> None:
        """Execute callbacks until shutdown. rclpy's loop asks ``Context.ok()`` (a lock and
        a call) before every wake-up; here a wake-up by a guard condition does (rclpy wakes
        the executor's guard at shutdown), and this loop before collecting the entities
        again and every 64th time."""
        wakes = 0
        tighten_timer_slack()
        self._serving = True  # hot waits repeat in C until Python has to act (_rclhot.serve)
        try:
            self._spin_loop(wakes)
        finally:
            self._serving = False

    def _spin_loop(self, wakes: int) -> None:
        while not self._is_shutdown:
            if (self._lists is None or self._entities_changed or not wakes & 63) and \
                    not self._context.ok():
                return
            self.spin_once()
            wakes += 1

    def _wake_hot(self, timeout_ns: int) -> None:
        """The blocking wait of the loop: subscriptions, timers, guard conditions only.

        Over rcl's C API (:mod:`._rclhot`) unless ``LOWER_BODY_ACCELERATION=python`` or the
        extension was not built; both paths run the same callbacks in the same order.
        """
        if self._hot_path_rcl:
            self._wake_hot_rcl(timeout_ns)
        else:
            self._wake_hot_python(timeout_ns)

    def _wake_hot_rcl(self, timeout_ns: int) -> None:
        """:meth:`_wake_hot_python` with the wait set filled, waited on and read in C, bytes
        taken in C, and in :meth:`spin` the waits repeated in C (``_rclhot.serve``) until
        Python has to act. :meth:`_end_if_entities_changed` matters more here: C holds raw
        pointers."""
        wait_idx = self._hot_wait_idx  # the indices returned are into these entities
        if self._serving and self._serve_lazy_args is not None and not self._receivers:
            try:
                ready = _rclhot.serve(
                    self._serve_flags, self._hot_ws_ptr, self._hot_wait_ptrs, self._hot_timer_ptrs,
                    self._hot_guard_ptrs, time.monotonic_ns() + timeout_ns,
                    self._serve_callbacks, *self._serve_lazy_args)
            except (InvalidHandle, RCLError) as err:  # from a callback, as below
                self._callback_failed(err)
                return
            if ready is None:  # the cold poll is due, shut down, or the entities changed
                return
            ready_subs, ready_timers, ready_guards = ready
        else:
            ready_subs, ready_timers, ready_guards = _rclhot.wait(
                self._hot_ws_ptr, self._hot_wait_ptrs, self._hot_timer_ptrs,
                self._hot_guard_ptrs, timeout_ns)
        self._run_ready([wait_idx[j] for j in ready_subs], ready_timers, ready_guards)

    def _wake_hot_python(self, timeout_ns: int) -> None:
        """The hot wait through rclpy's binding (the C path's comparison, and where it is not
        built).

        Subscriptions, timers and guard conditions only, resolved at :meth:`_collect`;
        what is ready runs through :meth:`_run_ready`, as on the C path."""
        ws = self._hot_ws
        ws.clear_entities()
        add = ws.add_subscription
        subs = self._hot_subs
        for i in self._hot_wait_idx:
            add(subs[i][0])
        add = ws.add_timer
        for entry in self._hot_timers:
            add(entry[0])
        add = ws.add_guard_condition
        for handle in self._hot_guards:
            add(handle)
        ws.wait(timeout_ns)
        index, guard_index = self._hot_index, self._hot_guard_index
        self._run_ready(
            [index[p] for p in ws.get_ready_entities('subscription')],
            [index[p] for p in ws.get_ready_entities('timer')] if self._hot_timers else (),
            [guard_index[p] for p in ws.get_ready_entities('guard_condition')])

    def _run_ready(self, subs, timers, guards) -> None:
        """Run what a hot wait found ready (indices into the hot lists), either path:
        timers, the lazy readers, one message per ready reader (a second one queued keeps
        it ready for the next wait, and the take that finds none is saved), then
        the guard conditions."""
        if self._is_shutdown:
            return
        if guards:
            if not self._context.ok():
                raise ExternalShutdownException()
            if self._guard_index in guards:
                self._lists = None  # a node added or removed an entity: collect again
                self._next_cold_ns = 0  # and serve what it added at once
        self._pause_receivers()
        try:
            self._run_ready_callbacks(subs, timers, guards)
        finally:
            self._resume_receivers()

    def _run_ready_callbacks(self, subs, timers, guards) -> None:
        try:
            for i in timers:
                handle, callback = self._hot_timers[i]
                if handle.is_timer_ready():
                    handle.call_timer()
                    callback()
                    self._end_if_entities_changed()
            if self._hot_lazy_idx:
                self._serve_lazy()
            for i in subs:
                self._serve_one(i)
            if guards:
                ptrs = self._hot_guard_ptrs
                self._call_guards([ptrs[i] for i in guards])
        except _EntitiesChanged:
            pass
        except (InvalidHandle, RCLError) as err:
            self._callback_failed(err)

    def _end_if_entities_changed(self) -> None:
        """End the wake-up after a callback that created or destroyed an entity.

        rclpy's ``wake()`` flags it (:meth:`wake`). A reader destroyed by the callback of
        another one ready in the same wake-up would be taken from next: rcl refuses with
        ``RCLError`` "subscription pointer is invalid", which would end the node, and the C
        path holds raw pointers. What was ready and not yet served is ready again
        at the next wait, after the lists are collected again.
        """
        if self._entities_changed:
            raise _EntitiesChanged

    def _callback_failed(self, err: Exception) -> None:
        """A callback of this wake-up destroyed an entity (``InvalidHandle``) or shut the
        context down (then rcl refuses with ``RCLError``): collect the entities again, and
        :meth:`spin` asks the context next. An ``RCLError`` with the context up is real."""
        if isinstance(err, RCLError) and self._context.ok():
            raise err
        self._lists = None

    def _call_guards(self, ready_guards) -> None:
        """Run the callbacks of the ready guard conditions the nodes created."""
        for p in ready_guards:
            gc = self._by_ptr.get(p)
            if gc is not None:
                gc.callback()

    def _take_event(self, waitable):
        """A waitable's data, or ``_UNREADABLE`` if rclpy cannot convert it.

        rclpy 7.1 builds the event's Python object in C++; for an event it has no type for
        (``RuntimeError: Unable to convert call argument '0' to Python object``, e.g. with
        stacks of another build on the same domain) that raises and would end the node.
        The event is dropped with one log line instead.
        """
        try:
            return waitable.take_data()
        except RuntimeError as err:
            if not getattr(self, '_event_error_logged', False):
                self._event_error_logged = True
                nodes = self.get_nodes()
                if nodes:
                    nodes[0].get_logger().error(f'a QoS event could not be read, ignored: {err}')
            return _UNREADABLE

    def _wake(self, ws, cold: bool, timeout_ns: int, waitables=None) -> None:
        """Wait on ``ws`` (with the cold entities if ``cold``, and ``waitables`` instead of
        the requested ones if given), then run what is ready."""
        subs, timers, services, clients, guards, requested = self._lists
        if waitables is None:
            waitables = requested
        if not cold:
            services = clients = waitables = ()
        with ExitStack() as stack:
            for w in waitables:
                stack.enter_context(w)
            ws.clear_entities()
            for s in subs:
                ws.add_subscription(s.handle)
            for t in timers:
                ws.add_timer(t.handle)
            for s in services:
                ws.add_service(s.handle)
            for c in clients:
                ws.add_client(c.handle)
            for g in guards:
                ws.add_guard_condition(g.handle)
            ws.add_guard_condition(self._guard.handle)
            ws.add_guard_condition(self._sigint_gc.handle)
            for w in waitables:
                w.add_to_wait_set(ws)
            ws.wait(timeout_ns)
            if self._is_shutdown:
                return
            ready_guards = ws.get_ready_entities('guard_condition')
            if ready_guards and not self._context.ok():  # shutdown wakes the executor's guard
                raise ExternalShutdownException()
            data = [(w, d) for w in waitables if w.is_ready(ws)
                    and (d := self._take_event(w)) is not _UNREADABLE]
            ready_timers = ws.get_ready_entities('timer')
            ready_subs = ws.get_ready_entities('subscription')
            ready_services = ws.get_ready_entities('service') if cold else ()
            ready_clients = ws.get_ready_entities('client') if cold else ()
        if self._guard.handle.pointer in ready_guards:
            self._lists = None  # a node added or removed an entity: collect again
            self._next_cold_ns = 0  # and serve what it added at once
        by_ptr = self._by_ptr
        try:
            for p in ready_timers:
                tmr = by_ptr[p]
                if tmr.handle.is_timer_ready():
                    tmr.handle.call_timer()
                    tmr.callback()
                    self._end_if_entities_changed()
            for p in ready_subs:
                sub = by_ptr[p]
                with_info = sub._callback_type is Subscription.CallbackType.WithMessageInfo
                while (taken := _take(sub)) is not None:
                    if with_info:
                        sub.callback(*taken)
                    else:
                        sub.callback(taken[0])
                    self._end_if_entities_changed()
            self._serve_services([by_ptr[p] for p in ready_services])
            self._serve_clients([by_ptr[p] for p in ready_clients])
            self._call_guards(ready_guards)
        except _EntitiesChanged:
            pass  # the rest is ready again at the next wait; the events taken run below
        except (InvalidHandle, RCLError) as err:
            self._callback_failed(err)
            if isinstance(err, RCLError):
                return  # the context is down: the rest of this wake-up is moot
        self._run_events(data)

    def _serve_services(self, services) -> None:
        for srv in services:
            request, header = srv.handle.service_take_request(srv.srv_type.Request)
            if header is not None:
                srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
                self._end_if_entities_changed()

    def _serve_clients(self, clients) -> None:
        for cli in clients:
            header, response = cli.handle.take_response(cli.srv_type.Response)
            if header is None:
                continue
            try:
                future = cli.get_pending_request(header.request_id.sequence_number)
            except KeyError:
                continue  # cancelled
            future._set_executor(self)
            future.set_result(response)

    def _run_events(self, data) -> None:
        """Run the QoS event callbacks of the events taken (waitable, data)."""
        for w, d in data:
            coro = w.execute(d)
            try:
                coro.send(None)
            except StopIteration:
                pass
            else:
                self.create_task(coro)  # it awaits: the stock path resumes it

    def _poll_cold_rcl(self) -> None:
        """The cold tier over rcl's C API: services, clients and the requested QoS events
        only (the hot wait that follows serves the rest), polled without blocking: a cold
        poll through :meth:`_wake` costs several times more, 100 times a second."""
        ws_ptr, service_ptrs, client_ptrs, event_ptrs = self._cold_rcl
        ready_services, ready_clients, ready_events = _rclhot.poll(
            ws_ptr, service_ptrs, client_ptrs, event_ptrs)
        try:
            if self._hot_lazy_idx:
                self._serve_lazy()
        except _EntitiesChanged:
            return
        except (InvalidHandle, RCLError) as err:
            self._callback_failed(err)
            return
        if not (ready_services or ready_clients or ready_events):
            return
        services, clients, events = self._cold_entities
        for i in ready_events:  # what EventHandler.is_ready(wait_set) records: take_data
            events[i]._ready_to_take_data = True  # takes nothing without it (rclpy 7.1)
        data = [(w, d) for w in (events[i] for i in ready_events)
                if (d := self._take_event(w)) is not _UNREADABLE]
        try:
            self._serve_services([services[i] for i in ready_services])
            self._serve_clients([clients[i] for i in ready_clients])
        except _EntitiesChanged:
            pass
        except (InvalidHandle, RCLError) as err:
            self._callback_failed(err)
            if isinstance(err, RCLError):
                return
        self._run_events(data)


def _take(sub):
    """rclpy's take of ``sub``, or of its allowed writers only (:func:`writers.restrict`)."""
    allowed = writers.writers_of(sub)
    if allowed is None:
        return sub.handle.take_message(sub.msg_type, sub.raw)
    return writers.take_checked(sub, allowed)


class CheckedSingleThreadedExecutor(rclpy.executors.SingleThreadedExecutor):
    """rclpy's SingleThreadedExecutor whose takes check a restricted reader's writers
    (:func:`writers.restrict`), as :class:`LeanExecutor`'s do."""

    def _take_subscription(self, sub):
        allowed = writers.writers_of(sub)
        if allowed is None:
            return super()._take_subscription(sub)
        try:
            taken = writers.take_checked(sub, allowed)
        except InvalidHandle:
            return None
        if taken is None:
            return None
        args = (taken[0],) if sub._callback_type is Subscription.CallbackType.MessageOnly \
            else taken

        async def _execute():
            await rclpy.executors.await_or_execute(sub.callback, *args)
        return _execute


def tighten_timer_slack() -> None:
    """Let the kernel end this thread's timed waits on time (``PR_SET_TIMERSLACK``, 1 ns).

    Linux lets a timed wait end up to the thread's timer slack late (default 50 µs), and a
    wait that does not block at all is one too: the executor's cold poll (a zero-timeout
    ``rcl_wait``) would sleep the slack, 100 times a second on the loop's thread, i.e. in
    the critical path of whatever arrived meanwhile. Only the calling thread; nothing where
    ``prctl`` is missing.
    """
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(29, 1, 0, 0, 0)  # PR_SET_TIMERSLACK = 29
    except (OSError, AttributeError):
        pass


def _is_default_event_handler(waitable) -> bool:
    """One of the QoS event handlers rclpy 7.1 adds to every publisher and subscription on
    its own (``_default_incompatible_qos_callback``, ``_default_incompatible_type_callback``:
    they log a warning and nothing else)."""
    callback = getattr(waitable, 'callback', None)
    return (isinstance(waitable, EventHandler)
            and getattr(callback, '__name__', '').startswith('_default_'))


def take_raw(subscription: Subscription):
    """The next waiting message of a raw ``subscription`` as (bytes, message info), or None:
    what its callback is handed, taken outside the executor (rclpy's binding; of its allowed
    writers only where it is restricted)."""
    return _take(subscription)


def set_lazy(node: Node, subscription, lazy: bool) -> None:
    """:meth:`LeanExecutor.set_lazy` for ``node``'s executor (nothing under another one)."""
    executor = node.executor
    if isinstance(executor, LeanExecutor):
        executor.set_lazy(subscription, lazy)


def raw_publish(publisher):
    """A function publishing serialized bytes on ``publisher`` without rclpy's wrapper.

    ``Publisher.publish`` enters the handle's context and checks the message type on every
    call, a cost on top of the rclpy 7.1 binding's ``publish_raw`` itself. For the
    loop's 1 kHz writers, which publish only bytes from one thread. A publish after the
    publisher was destroyed raises ``RCLError`` ("publisher pointer is invalid"; the wrapper:
    ``InvalidHandle``), never a crash (tested). Falls back to ``publisher.publish`` where
    the binding is not found (another rclpy).
    """
    inner = getattr(publisher, '_Publisher__publisher', None)
    return getattr(inner, 'publish_raw', None) or publisher.publish


def publisher_pointer(publisher) -> int:
    """The address of ``publisher``'s rcl publisher, for compiled code that publishes on it
    (rclpy's handle; raises once the publisher is destroyed)."""
    return publisher.handle.pointer


def liveliness_alive_count(subscription) -> int | None:
    """The current ``alive_count`` of a subscription's liveliness, read now (None if the
    subscription has no liveliness event handler or rclpy cannot read it).

    rclpy reports liveliness only as events. A supervisor that missed the event of a peer
    coming back (an event dropped as unreadable, see :meth:`LeanExecutor._take_event`) would
    keep that peer lost forever, so the master and the sim re-read the status of the peers
    they hold lost. Reads rclpy 7.1's event handle (a private attribute of
    ``rclpy.event_handler.EventHandler``); the read also clears the pending change counts,
    which nothing here uses.
    """
    from rclpy.event_handler import QoSSubscriptionEventType

    for handler in getattr(subscription, 'event_handlers', ()):
        if handler.event_type != QoSSubscriptionEventType.RCL_SUBSCRIPTION_LIVELINESS_CHANGED:
            continue
        event = getattr(handler, '_EventHandler__event', None)
        if event is None:
            return None
        try:
            with event:
                return int(event.take_event().alive_count)
        except (RuntimeError, AttributeError):
            return None
    return None


def make_executor(context=None):
    """The executor every process uses.

    :class:`LeanExecutor` (single-threaded, like rclpy's SingleThreadedExecutor, with a
    shorter path per callback; see ``make bench``). rclpy 7.1's experimental EventsExecutor
    is not an option: it does not fire timers (and spin() does not return on shutdown), and
    every node relies on wall-clock timers for its watchdogs. ``LOWER_BODY_EXECUTOR=single``
    selects the stock executor (:class:`CheckedSingleThreadedExecutor`: its take checks
    the sender too; rclpy's own executors, which tests use, do not).
    """
    if executor_kind() == 'single':
        return CheckedSingleThreadedExecutor(context=context)
    return LeanExecutor(context=context)


def executor_kind() -> str:
    """Which executor :func:`make_executor` makes: ``lean`` (:class:`LeanExecutor`) or
    ``single`` (rclpy's SingleThreadedExecutor, ``LOWER_BODY_EXECUTOR=single``)."""
    return 'single' if os.environ.get(EXECUTOR_ENV, 'lean') == 'single' else 'lean'
