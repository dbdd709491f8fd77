"""All nodes of a run in one process and one executor (for tests, and for users who want
one process). Same nodes, same parameters as the launcher (:mod:`.stack`)."""
from __future__ import annotations

import gc
import time

import rclpy
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py.errors import LowerBodyError
from lower_body_runtime.dds_profile import use_stack_dds_profile
from lower_body_runtime.duplicates import DuplicateGuard
from lower_body_runtime.executor import make_executor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter


def _node_class(role: str):
    if role == 'sim':
        from lower_body_sim.node import SimNode
        return SimNode
    if role == 'master':
        from lower_body_master.node import MasterNode
        return MasterNode
    if role == 'slave':
        from joint_slave.node import SlaveNode
        return SlaveNode
    if role == 'state_publisher':
        from lower_body_bringup.state_publisher import StatePublisherNode
        return StatePublisherNode
    if role == 'foxglove':
        from lower_body_bringup.live_view import LiveViewNode
        return LiveViewNode
    from lower_body_bringup.recorder import RecorderNode
    return RecorderNode


class NameTakenError(LowerBodyError):
    """A node of the run found its name held by a node already running on the domain."""


def run_inprocess(spec: StackSpec, timeout_s: float = 600.0, started=None,
                  extra=None) -> dict:
    """Run ``spec`` in this process until the master finishes (or ``timeout_s`` of wall
    time); return the nodes by name (destroyed, but their counters readable).

    Uses its own rclpy context, so it can run inside a test process. ``started(context,
    nodes)``, if given, is called once every node exists, before spinning (a test running
    this in a thread uses it to watch the nodes and to stop the run with
    ``context.try_shutdown()``). ``extra(context)``, if given, returns more nodes (a user's
    client, say) spun with the stack's and destroyed with them.

    Each of the stack's nodes claims its name as a node process does
    (:class:`~lower_body_runtime.duplicates.DuplicateGuard`); if one finds its name taken,
    the run ends before it spins and :class:`NameTakenError` says which.
    """
    # An earlier run's nodes and context, left in reference cycles, would keep their DDS
    # participant, and with it their names, in the graph this run's nodes look at.
    gc.collect()
    use_stack_dds_profile()
    start_ns = time.time_ns()
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes, guards = {}, []
    executor = make_executor(context)
    try:
        for ns in spec.nodes():
            overrides = [Parameter(k, value=v) for k, v in ns.parameters.items()]
            node = _node_class(ns.role)(ns.name, context=context, parameter_overrides=overrides)
            nodes[ns.name] = node
            executor.add_node(node)
        guards = [DuplicateGuard(name, node, start_ns) for name, node in nodes.items()]
        taken = [g.own.node for g in guards if g.exit_code]
        if taken:
            raise NameTakenError(f'nodes already running on ROS domain '
                                 f'{context.get_domain_id()}: {", ".join(taken)}')
        for node in (extra(context) if extra is not None else ()):
            nodes[node.get_name()] = node
            executor.add_node(node)
        watchdog = next(iter(nodes.values()))
        watchdog.create_timer(timeout_s, context.try_shutdown,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        if started is not None:
            started(context, nodes)
        try:
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
    finally:
        for guard in guards:
            guard.close()
        for node in reversed(list(nodes.values())):
            node.destroy_node()
        executor.shutdown()
        context.try_shutdown()
    return nodes
