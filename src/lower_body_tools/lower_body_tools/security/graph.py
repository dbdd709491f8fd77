"""Each node's access, read from the real graph: the stack's nodes started in this process
for a moment, then rclpy's graph API asked, node by node, for its publishers,
subscriptions, services and clients.

The nodes are the launcher's (:meth:`StackSpec.nodes`), with what every node process adds
(the name claims of :class:`~lower_body_runtime.duplicates.DuplicateGuard`), so the graph
is the deployed one: parameter, type-description and lifecycle services, ``/rosout`` and
``/parameter_events`` are there as the nodes really have them. The recorder records every
topic of the graph; it subscribes the rest once its ``/joint_states`` hold is over, so the
graph is read after that.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
from pathlib import Path

from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.launcher import enclave
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py import topics
from lower_body_msgs_py.errors import LowerBodyError
from lower_body_runtime.duplicates import CLAIMS_TOPIC
from lower_body_tools.security.policy import NodeAccess
from rclpy.clock import Clock, ClockType

#: How long the nodes may take to reach their full graph [s, wall]: a bound, not a wait.
READ_TIMEOUT_S = 60.0
#: How often the graph is checked for completeness [s, wall].
POLL_PERIOD_S = 0.02
#: Publishers a node creates only when it needs them, absent from a healthy graph: the
#: name-claim guard's /diagnostics status, on a name conflict; and what the guard creates
#: a moment after the start, perhaps after the graph was read: its claim, which it also hears.
ON_DEMAND_PUBLISHERS = (topics.DIAGNOSTICS, CLAIMS_TOPIC)
ON_DEMAND_SUBSCRIPTIONS = (CLAIMS_TOPIC,)


class PolicyGraphError(LowerBodyError):
    """The graph could not be read (printed, exit code 1)."""


def node_access(graph_node, name: str, namespace: str, enclave_path: str) -> NodeAccess:
    """What the node ``namespace``/``name`` uses, as ``graph_node``'s graph API sees it."""
    def names(query) -> frozenset[str]:
        return frozenset(n for n, _types in query(name, namespace))

    return NodeAccess(enclave=enclave_path, node=name, namespace=namespace,
                      publish=names(graph_node.get_publisher_names_and_types_by_node),
                      subscribe=names(graph_node.get_subscriber_names_and_types_by_node),
                      reply=names(graph_node.get_service_names_and_types_by_node),
                      request=names(graph_node.get_client_names_and_types_by_node))


def graph_spec(spec: StackSpec, folder: Path) -> StackSpec:
    """``spec`` as started to read its graph: the recording (if any) into ``folder``, the
    live view on any free port, the master holding (no motion is needed)."""
    return dataclasses.replace(spec, record=str(folder / 'policy.mcap') if spec.record else None,
                               foxglove_port=0, exit_when_done=False)


def _complete(access: dict[str, NodeAccess], recorder: str | None) -> bool:
    """The recorder (if any) has opened /joint_states: its hold is over, and its graph scan,
    in the same callback, has subscribed every other topic."""
    return recorder is None or topics.JOINT_STATES in access[recorder].subscribe


@contextlib.contextmanager
def discovery_off():
    """``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF`` for the participants created inside (rcl reads
    it at init): the nodes see their own graph and no other participant sees them, so
    their set-points and commands never reach a stack running on the same domain. The
    environment is restored afterwards (the stack's DDS profile choice edits it too)."""
    saved = dict(os.environ)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def stack_access(spec: StackSpec, timeout_s: float = READ_TIMEOUT_S) -> list[NodeAccess]:
    """Every node of ``spec`` with its enclave and what it uses, sim first.

    Starts the nodes in this process (their own rclpy context, discovery off:
    :func:`discovery_off`) and stops them once the graph is complete; raises
    :class:`PolicyGraphError` if it is not within ``timeout_s``.
    """
    with tempfile.TemporaryDirectory(prefix='lower_body_policy_') as tmp, discovery_off():
        run = graph_spec(spec, Path(tmp))
        specs = run.nodes()
        recorder = next((ns.name for ns in specs if ns.role == 'recorder'), None)
        result: dict[str, list[NodeAccess]] = {}
        keep = []  # the poll timer, alive while the nodes spin

        def started(context, nodes) -> None:
            graph_node = nodes[specs[0].name]

            def poll() -> None:  # in the executor: between callbacks, never inside one
                access = {ns.name: node_access(graph_node, ns.name, nodes[ns.name]
                                               .get_namespace(), enclave(ns)) for ns in specs}
                if _complete(access, recorder):
                    result['access'] = [with_on_demand(access[ns.name]) for ns in specs]
                    context.try_shutdown()

            keep.append(graph_node.create_timer(
                POLL_PERIOD_S, poll, clock=Clock(clock_type=ClockType.STEADY_TIME)))

        run_inprocess(run, timeout_s=timeout_s, started=started)
    if 'access' not in result:
        raise PolicyGraphError(f'the graph of the stack was not complete after {timeout_s:g} s '
                               '(the recorder did not open /joint_states)')
    return result['access']


def with_on_demand(access: NodeAccess) -> NodeAccess:
    """``access`` with :data:`ON_DEMAND_PUBLISHERS` and :data:`ON_DEMAND_SUBSCRIPTIONS`
    allowed too."""
    return dataclasses.replace(access, publish=access.publish | set(ON_DEMAND_PUBLISHERS),
                               subscribe=access.subscribe | set(ON_DEMAND_SUBSCRIPTIONS))
