"""``lower_body_ros2``: ``ros2 topic|node|service|bag ...`` for a machine without the ROS 2 CLI.

    lower_body_ros2 topic list -t
    lower_body_ros2 topic echo /joint_states --once
    lower_body_ros2 topic hz /clock --window 1000
    lower_body_ros2 topic info /joint_states -v
    lower_body_ros2 node list
    lower_body_ros2 service list -t
    lower_body_ros2 service call /lower_body/master/enable std_srvs/srv/Trigger
    lower_body_ros2 bag info runs/RUN/ppd/recording.mcap
    lower_body_ros2 bag recover cut_short.mcap [complete.mcap]
    lower_body_ros2 bag report RUN/ppd/recording.mcap RUN/ctc/recording.mcap --out RUN
    lower_body_ros2 security policy --legs both --mode ctc --record -o policy.xml
"""
from __future__ import annotations

import argparse
import sys
from typing import TextIO

from lower_body_msgs_py.errors import LowerBodyError
from lower_body_tools.cli import security
from lower_body_tools.cli.graph import DURABILITY_CHOICES, RELIABILITY_CHOICES


def build_parser() -> argparse.ArgumentParser:
    """Sub-commands and options, named as ``ros2``'s."""
    p = argparse.ArgumentParser(prog='lower_body_ros2', description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split('\n\n', 1)[1])
    cmds = p.add_subparsers(dest='command', required=True)

    topic = cmds.add_parser('topic', help='topics of the graph').add_subparsers(
        dest='verb', required=True)
    t_list = topic.add_parser('list', help='output a list of available topics')
    t_list.add_argument('-t', '--show-types', action='store_true',
                        help='additionally show the topic type')
    t_list.add_argument('--include-hidden-topics', action='store_true')
    t_info = topic.add_parser('info', help='print information about a topic')
    t_info.add_argument('topic_name')
    t_info.add_argument('-v', '--verbose', action='store_true',
                        help='node, GID and QoS of each publisher and subscription')
    t_echo = topic.add_parser('echo', help='output messages from a topic')
    t_echo.add_argument('topic_name')
    t_echo.add_argument('--once', action='store_true', help='print the first message and exit')
    t_echo.add_argument('--qos-reliability', choices=RELIABILITY_CHOICES)
    t_echo.add_argument('--qos-durability', choices=DURABILITY_CHOICES)
    t_echo.add_argument('--qos-depth', type=int)
    t_echo.add_argument('--field', help="print only this field, e.g. 'header.stamp'")
    t_echo.add_argument('--no-arr', action='store_true', help="don't print array fields")
    t_echo.add_argument('--no-str', action='store_true', help="don't print string fields")
    t_echo.add_argument('--truncate-length', type=int, default=128,
                        help='truncate arrays and strings longer than this (default 128)')
    t_echo.add_argument('--full-length', '-f', action='store_true',
                        help='do not truncate arrays and strings')
    t_echo.add_argument('--timeout', type=float, help='stop after this many seconds')
    t_hz = topic.add_parser('hz', help='print the average publishing rate')
    t_hz.add_argument('topic_name')
    t_hz.add_argument('--window', '-w', type=int, default=10000,
                      help='window size, in # of messages, for the statistics')
    t_hz.add_argument('--duration', type=float,
                      help='stop after this many seconds (not in ros2: for scripts)')
    for sub in (t_list, t_info, t_echo, t_hz):
        sub.add_argument('--spin-time', type=float, default=None,
                         help='wait this long for discovery [s] (default: until the view '
                         'stays unchanged 1.5 s, at most 5 s)')

    node = cmds.add_parser('node', help='nodes of the graph').add_subparsers(
        dest='verb', required=True)
    n_list = node.add_parser('list', help='output a list of available nodes')
    n_list.add_argument('-a', '--all', action='store_true', help='include hidden nodes')
    n_list.add_argument('-c', '--count-nodes', action='store_true',
                        help='only print the number of nodes')
    n_list.add_argument('--spin-time', type=float, default=None,
                        help='wait this long for discovery [s] (default: until the view '
                        'stays unchanged 1.5 s, at most 5 s)')

    service = cmds.add_parser('service', help='services of the graph').add_subparsers(
        dest='verb', required=True)
    s_list = service.add_parser('list', help='output a list of available services')
    s_list.add_argument('-t', '--show-types', action='store_true',
                        help='additionally show the service type')
    s_list.add_argument('--include-hidden-services', action='store_true')
    s_call = service.add_parser('call', help='call a service')
    s_call.add_argument('service_name')
    s_call.add_argument('service_type', help="e.g. 'std_srvs/srv/Trigger'")
    s_call.add_argument('values', nargs='?', default=None,
                        help="the request's fields as YAML, e.g. '{data: true}'")
    s_call.add_argument('--timeout', type=float, default=10.0,
                        help='longest wait for the service and its answer [s] (default 10)')
    for sub in (s_list, s_call):
        sub.add_argument('--spin-time', type=float, default=None,
                         help='wait this long for discovery [s] (default: until the view '
                         'stays unchanged 1.5 s, at most 5 s)')

    bag = cmds.add_parser('bag', help='MCAP recordings').add_subparsers(
        dest='verb', required=True)
    b_info = bag.add_parser('info', help='print information about a recording')
    b_info.add_argument('bag_path')
    b_recover = bag.add_parser('recover', help='rewrite a recording cut short (no summary, '
                               'e.g. the recorder was killed) into a complete MCAP file')
    b_recover.add_argument('bag_path', help='the MCAP file to read')
    b_recover.add_argument('out_path', nargs='?', default=None,
                           help='where to write the complete file (default: replace the input)')
    b_report = bag.add_parser('report', help='report.md and plots from recordings alone '
                              '(same as lower_body_report)')
    b_report.add_argument('bag_paths', nargs='+')
    b_report.add_argument('--out', default='.', help='folder for report.md and the PNGs')

    security.add_parser(cmds)
    return p


def _graph_command(a: argparse.Namespace, out: TextIO, teardown=None) -> int:
    """Run a graph command on a DDS participant of its own. ``teardown(code)``, if given,
    is a context manager around the participant's teardown (the console entry point's
    deadline), entered once the command's output is flushed."""
    import contextlib

    import rclpy
    from lower_body_tools.cli import service as s
    from lower_body_tools.cli import topic as t
    from lower_body_tools.cli.graph import DEFAULT_SPIN_S, cli_node

    if a.command == 'service' and a.verb == 'call':
        request = s.request_for(a.service_type, a.values)  # bad input: no DDS participant

    context = rclpy.Context()
    rclpy.init(args=['lower_body_ros2'], context=context)
    node = cli_node(context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spin = a.spin_time  # None: until discovery settles (graph.discovery_wait)
    code = 0
    try:
        if a.command == 'node':
            names = t.node_list(node, spin, a.all)
            print(len(names) if a.count_nodes else '\n'.join(names), file=out)
        elif a.command == 'service' and a.verb == 'list':
            print('\n'.join(s.service_list(node, a.show_types, spin,
                                           a.include_hidden_services)), file=out)
        elif a.command == 'service':
            code = s.call(node, executor, a.service_name, *request, a.timeout, out)
        elif a.verb == 'list':
            print('\n'.join(t.topic_list(node, a.show_types, spin,
                                         a.include_hidden_topics)), file=out)
        elif a.verb == 'info':
            print(t.topic_info(node, a.topic_name, a.verbose, spin), file=out)
        elif a.verb == 'echo':
            t.echo(node, executor, a.topic_name, once=a.once, reliability=a.qos_reliability,
                   durability=a.qos_durability, depth=a.qos_depth, field=a.field,
                   no_arr=a.no_arr, no_str=a.no_str,
                   truncate_length=None if a.full_length else a.truncate_length,
                   timeout_s=a.timeout, spin_time_s=spin or DEFAULT_SPIN_S, out=out)
        elif a.verb == 'hz':
            t.hz(node, executor, a.topic_name, window=a.window, duration_s=a.duration,
                 spin_time_s=spin or DEFAULT_SPIN_S, out=out)
    except KeyboardInterrupt:
        pass
    except (LowerBodyError, OSError, ValueError) as err:  # said before the teardown
        print(err, file=sys.stderr)
        code = 1
    finally:
        out.flush()
        sys.stderr.flush()
        with (teardown or (lambda _code: contextlib.nullcontext()))(code):
            executor.shutdown()
            node.destroy_node()
            context.try_shutdown()
    return code


#: The console command's bound on its DDS participant's teardown [s] (see console_main).
TEARDOWN_DEADLINE_S = 3.0


def console_main() -> int:
    """Console entry point ``lower_body_ros2``: :func:`main`, with the DDS participant's
    teardown bounded by ``runtime.teardown_deadline`` as the nodes' is (Fast DDS 2.14 can
    stay stuck deleting a participant, after the command's output).
    The command's output and exit code stand; only the teardown is cut short."""
    from lower_body_runtime.node_process import teardown_deadline

    return main(teardown=lambda code: teardown_deadline(TEARDOWN_DEADLINE_S, code,
                                                        'lower_body_ros2'))


def main(argv: list[str] | None = None, out: TextIO | None = None, teardown=None) -> int:
    """The ``lower_body_ros2`` command (in process: the tests call it); ``teardown`` as
    for :func:`_graph_command`."""
    a = build_parser().parse_args(argv)
    out = out or sys.stdout
    try:
        if a.command == 'bag':
            if a.verb == 'info':
                from lower_body_tools.cli.bag import bag_info
                print(bag_info(a.bag_path), file=out)
                return 0
            if a.verb == 'recover':
                from lower_body_tools.cli.bag import bag_recover
                print(bag_recover(a.bag_path, a.out_path), file=out)
                return 0
            from lower_body_bringup.report import main as report_main
            return report_main([*a.bag_paths, '--out', a.out])
        if a.command == 'security':
            return security.policy_command(a, out)
        return _graph_command(a, out, teardown)
    except (LowerBodyError, OSError, ValueError) as err:
        print(err, file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(console_main())
