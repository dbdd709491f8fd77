"""``lower_body_ros2 security policy``: the stack's SROS2 access-control policy, one
enclave per node, generated from the graph of the stack's nodes (docs/security.md)."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    from lower_body_bringup.stack import StackSpec


def add_parser(cmds) -> None:
    """``security policy`` and its options (the launcher's stack options)."""
    security = cmds.add_parser('security', help='SROS2 access control').add_subparsers(
        dest='verb', required=True)
    p = security.add_parser('policy', help='write the SROS2 policy of the stack: one enclave '
                            'per node, each allowed what that node uses')
    p.add_argument('--legs', choices=('right', 'left', 'both'), default='right')
    p.add_argument('--mode', choices=('ppd', 'ctc'), default='ppd')
    p.add_argument('--clock-mode', choices=('lockstep', 'realtime'), default='lockstep')
    p.add_argument('--task', choices=('paper', 'walk', 'turn', 'hold', 'none'),
                   default='paper')
    p.add_argument('--record', action='store_true', help='the stack runs a recorder')
    p.add_argument('--tf', action='store_true', help='the stack runs state_publisher')
    p.add_argument('--foxglove', action='store_true', help='the stack runs the live view')
    p.add_argument('-o', '--output', metavar='policy.xml',
                   help='write the policy to this file (default: standard output)')


def spec_from_args(a: argparse.Namespace) -> StackSpec:
    """The stack the policy is for (the recording's path does not matter to it)."""
    from lower_body_bringup.stack import StackSpec

    return StackSpec(legs=a.legs, mode=a.mode, clock_mode=a.clock_mode, task=a.task,
                     record='recording.mcap' if a.record else None, tf=a.tf,
                     foxglove=a.foxglove)


def policy_command(a: argparse.Namespace, out: TextIO) -> int:
    """Start the stack's nodes for a moment, read their graph, write the policy."""
    from lower_body_tools.security.graph import stack_access
    from lower_body_tools.security.policy import policy_xml

    access = stack_access(spec_from_args(a))
    xml = policy_xml(access)
    if a.output:
        Path(a.output).write_text(xml, encoding='utf-8')
        print(f'{a.output}: {len(access)} enclaves: '
              + ', '.join(sorted(n.enclave for n in access)), file=out)
    else:
        out.write(xml)
    return 0
