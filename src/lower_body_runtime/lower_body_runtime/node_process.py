"""A node's process: ``main()`` of every node, its spin, its exit code and a bounded exit."""
from __future__ import annotations

from contextlib import contextmanager

import rclpy
from lower_body_runtime.dds_profile import use_stack_dds_profile
from lower_body_runtime.executor import RCLError, make_executor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin_until_shutdown(*nodes: Node, teardown_deadline_s: float | None = None,
                        also=()) -> int:
    """Spin ``nodes`` until Ctrl-C/SIGTERM or a node asks to stop; return the exit code.

    A node may set ``node.exit_code`` (int) and call ``rclpy.shutdown()`` or raise
    ``SystemExit`` to finish; the objects in ``also`` (e.g. a node's
    :class:`~lower_body_runtime.duplicates.DuplicateGuard`) may set an ``exit_code`` too,
    and the highest is the process's. With ``teardown_deadline_s`` (a node's own process
    only, see :func:`teardown_deadline`), each node's destruction must end within that time
    or the process exits with the exit code.
    """
    executor = make_executor()
    for node in nodes:
        executor.add_node(node)
    try:
        while True:
            try:
                executor.spin()
                break
            except RCLError as err:
                # rcl refusing one request (e.g. a lifecycle transition invalid in the
                # current state, raised inside rclpy's own service handler) must not take a
                # control node down: report it and keep spinning.
                if not nodes[0].context.ok():
                    break  # shutting down: a publish raced with the context's end
                nodes[0].get_logger().error(f'callback failed, node keeps running: {err}')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        while True:
            try:
                _clean_up(nodes, teardown_deadline_s, also)
                break
            except KeyboardInterrupt:  # see _clean_up: retried, nothing is left half done
                pass
    return _exit_code((*nodes, *also))


def _exit_code(nodes) -> int:
    return max((getattr(n, 'exit_code', 0) for n in nodes), default=0)


#: How long a node's destruction (rclpy's and the DDS participant's teardown; a node's
#: ``close_outputs()``, e.g. the recorder's file, runs before and outside it) may take in a
#: node process before the process ends without it [s]: well above a normal teardown (the
#: recorder's of a two-leg run is the longest), below the launcher's SIGINT grace of 5 s.
TEARDOWN_DEADLINE_S = 3.0

try:  # the exit deadline in C (_deadline.c), built by setup.py where a compiler is
    from lower_body_runtime import _deadline
except ImportError:
    _deadline = None


@contextmanager
def teardown_deadline(seconds: float, exit_code: int, who: str):
    """End the process with ``exit_code`` if the block has not finished in ``seconds``.

    For a node process's last act: rmw_fastrtps deletes the DDS participant when the last
    node is destroyed, and Fast DDS 2.14 can stay stuck there for good (the main thread in
    ``DomainParticipant::set_listener`` and a receive thread on a lock in the discovery
    listener), holding the GIL, so neither Python nor SIGTERM gets through and the launcher
    has to SIGKILL it. By then everything the node had to do is done. A thread in C
    (:mod:`._deadline`) watches the time; where it was not built, faulthandler's watchdog,
    which exits with 1 and prints the stacks. Never use it in a process that runs anything
    else (a test session).
    """
    message = (f'{who}: the DDS teardown did not end within {seconds:g} s (Fast DDS, '
               f'participant deletion); exiting with code {exit_code} without it')
    if _deadline is not None:
        _deadline.arm(seconds, exit_code, message)
    else:
        import faulthandler
        import sys
        print(f'{who}: teardown deadline {seconds:g} s (faulthandler)', file=sys.stderr)
        faulthandler.dump_traceback_later(seconds, exit=True)
    try:
        yield
    finally:
        if _deadline is not None:
            _deadline.disarm()
        else:
            import faulthandler
            faulthandler.cancel_dump_traceback_later()


def _clean_up(nodes, deadline_s: float | None = None, also=()) -> None:
    """Destroy the nodes (each once; within ``deadline_s`` each, see
    :func:`teardown_deadline`) and shut rclpy down.

    One Ctrl-C both stops the executor (rclpy's handler shuts the context down) and raises
    ``KeyboardInterrupt`` at Python's next signal check, which can fall after the executor has
    already returned, i.e. in here, and the node would exit 1 with a traceback. Further
    SIGINTs are ignored from here on; an interrupted clean-up is resumed by the caller.
    """
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    for node in nodes:
        if not getattr(node, '_lower_body_destroyed', False):
            node._lower_body_destroyed = True
            if deadline_s is None:
                node.destroy_node()
                continue
            close_outputs = getattr(node, 'close_outputs', None)
            if close_outputs is not None:  # files are finished outside the deadline
                close_outputs()
            with teardown_deadline(deadline_s, _exit_code((*nodes, *also)), node.get_name()):
                node.destroy_node()
    rclpy.try_shutdown()


def stop_between_callbacks_on_sigint() -> None:
    """Make Ctrl-C stop the node between callbacks, never inside one.

    Call before ``rclpy.init``. rclpy's own SIGINT handler (installed by init, chained to
    the one found) shuts the context down, and the executor returns after the callback in
    progress; Python's default handler would also raise ``KeyboardInterrupt`` at whatever
    bytecode runs then. Inside the recorder's ``Writer.add_message`` that left half a record
    in the MCAP chunk, which ``finish()`` then wrote out: a recording unreadable past that
    chunk. SIGTERM already behaves this way.
    """
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _sigint_seen)


def _sigint_seen(_signum, _frame) -> None:
    """rclpy's handler has shut the context down: nothing to do at the Python level."""


def run_node(prog: str, factory, args: list[str] | None = None) -> int:
    """``main()`` of every node: init, build, spin, exit code — never a traceback for bad
    input.

    A malformed ``--ros-args``/``--params-file`` (rejected by rcl during init) or a bad
    parameter/config (``LowerBodyError`` from the node's constructor) prints one line naming
    the problem and returns 2. A node whose name another node already holds refuses to
    start (:mod:`lower_body_runtime.duplicates`, checked while it runs): one line, exit code
    :data:`~lower_body_runtime.duplicates.EXIT_CODE`.
    """
    import sys
    import time

    from lower_body_runtime.duplicates import DuplicateGuard

    start_ns = time.time_ns()  # the node's start, as it announces it
    use_stack_dds_profile()
    stop_between_callbacks_on_sigint()
    try:
        rclpy.init(args=args)
    except RCLError as err:
        print(f'{prog}: bad ROS arguments or parameter file: {err}', file=sys.stderr)
        return 2
    node, code = _construct(prog, factory)
    help_asked = wants_help(sys.argv[1:] if args is None else args)
    if node is None:
        if help_asked and code == 2:
            print(f'{USAGE.format(prog=prog)}\n\n{prog}: the parameter named above must be set '
                  f'to list the others, e.g. {prog} --help --ros-args -p NAME:=VALUE',
                  file=sys.stderr)
        _discard_half_built(prog, code)
        return code
    if help_asked:
        print(parameter_help(prog, node))
        if hasattr(node, 'discard_outputs'):  # built only to list its parameters: no files
            node.discard_outputs()
        with teardown_deadline(TEARDOWN_DEADLINE_S, 0, prog):
            node.destroy_node()
        rclpy.try_shutdown()
        return 0
    guard = DuplicateGuard(prog, node, start_ns)
    if guard.exit_code:  # refused at once (the host's lock of its name is held)
        _clean_up((node,), TEARDOWN_DEADLINE_S, (guard,))
        return guard.exit_code
    return spin_until_shutdown(node, teardown_deadline_s=TEARDOWN_DEADLINE_S, also=(guard,))


#: The first line of a node's ``--help``.
USAGE = 'usage: {prog} [--help] [--ros-args [-p NAME:=VALUE]... [--params-file FILE] ' \
        '[-r __node:=NAME]]'


def wants_help(argv) -> bool:
    """``-h`` or ``--help`` among a node's own arguments (those before ``--ros-args``)."""
    argv = list(argv)
    own = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    return '-h' in own or '--help' in own


def parameter_help(prog: str, node) -> str:
    """What ``PROG --help`` prints: the usage and every parameter the node declared, with
    its value (the default, or what ``--ros-args`` set) and its description."""
    lines = [USAGE.format(prog=prog), '',
             f'Parameters of {node.get_fully_qualified_name()} (name = value: description):']
    for name in sorted(node.list_parameters([], 0).names):  # depth 0: all of them
        description = node.describe_parameter(name).description
        value = node.get_parameter(name).value
        lines.append(f'  {name} = {value!r}' + (f': {description}' if description else ''))
    return '\n'.join(lines)


def _construct(prog: str, factory):
    """``(node, None)``, or ``(None, exit code)`` once the failure is printed.

    A constructor that raises has usually created its node, and with it the DDS
    participant, before it validated its parameters; that half-built node is left to
    :func:`_discard_half_built`. Returning (not handling it in here) drops the exception's
    traceback, the last reference to it outside a reference cycle.
    """
    import sys

    from lower_body_msgs_py.errors import LowerBodyError

    try:
        return factory(), None
    except LowerBodyError as err:
        print(f'{prog}: {err}', file=sys.stderr, flush=True)
        return None, 2
    except KeyboardInterrupt:
        return None, 0


def _discard_half_built(prog: str, code: int) -> None:
    """Destroy what a failed constructor left, within the teardown deadline.

    Left to the interpreter's exit, the half-built node's participant would be deleted
    outside any deadline, and Fast DDS's teardown hang (:func:`teardown_deadline`) could
    keep the process alive long after it had printed its error. The node sits in a reference
    cycle (its event callbacks are its bound methods), so it takes a collection.
    """
    import gc

    with teardown_deadline(TEARDOWN_DEADLINE_S, code, prog):
        gc.collect()
        rclpy.try_shutdown()
