"""Step 0 waits for the readers of ``/joint_states`` (docs/architecture.md, lockstep)."""
from __future__ import annotations

from lower_body_msgs_py import topics


def reader_count(publishers) -> int:
    """Readers of the joint states, on every topic they are published on (None: not)."""
    return sum(p.get_subscription_count() for p in publishers if p is not None)


def missing_nodes(node, names: list[str], task_topic: bool) -> list[str]:
    """The nodes of ``names`` with no joint-states reader on ``node``'s graph yet (the task
    rate topic's readers count when ``task_topic``)."""
    if not names:
        return []
    topics_ = [topics.JOINT_STATES] + ([topics.TASK_JOINT_STATES] if task_topic else [])
    here = {info.node_name for t in topics_ for info in node.get_subscriptions_info_by_topic(t)}
    return [n for n in names if n not in here]
