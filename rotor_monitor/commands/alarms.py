"""
``rotor-monitor alarms``: the operator console of the ``alarms`` and ``vibration/overall`` topics.

    rotor-monitor alarms [--namespace /cell3] [--once | --duration S]

For a pip-only install (rclpy wheels, no ``ros2 topic echo``): a terminal
table of every alarm source's level (coloured), the first-out source (the
first to leave OK since all were OK, with the time it did), the nearest
critical speed with its separation and required margin (the
``critical_speed`` status values of the comparator), each sensor's overall
vibration, and the level changes and critical-speed events scrolling
below. ``--once`` prints one table when the first alarm array has come
and exits (for scripts); ``--duration`` stops after that many seconds.
Without a terminal (a pipe, a log file) the changes are printed one per
line and the final table at the end, without colour.
"""
import argparse
import math
import sys
import time
from typing import Any

from rotor_monitor.alarms.console import AlarmBoard, print_changes, render, ros_namespace, watch


def register(sub: Any) -> None:
    """Add the ``alarms`` subcommand."""
    p = sub.add_parser('alarms', help='operator console: alarm levels, first-out, nearest '
                       'critical, events (no ros2 CLI needed)',
                       description='A terminal view of the alarms and vibration/overall '
                       'topics of one test cell.')
    p.add_argument('--namespace', default='', help='ROS namespace of the test cell, e.g. /cell3 '
                   '(default: none)')
    p.add_argument('--once', action='store_true',
                   help='print the table once the first alarm array has come, then exit')
    p.add_argument('--duration', type=float, default=0.0,
                   help='stop after this many seconds (default 0 = until Ctrl-C)')
    p.add_argument('--timeout', type=float, default=30.0,
                   help='with --once: give up after this many seconds without an alarm array '
                        '(default 30 s; exit 1)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Watch the topics until Ctrl-C, ``--duration`` or (``--once``) the first alarm array."""
    namespace = ros_namespace(args.namespace)
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rich.console import Console
    from rich.live import Live
    from rotor_monitor.ros.spin import init_with_stop_event
    console = Console()
    board = AlarmBoard()
    stop = init_with_stop_event()
    node = None
    try:
        node = rclpy.create_node('alarms_console', namespace=namespace,
                                 start_parameter_services=False)
        fresh = watch(node, board, None if console.is_terminal else print_changes())
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        title = f'rotor-monitor alarms {namespace or "/"}'
        limit = args.timeout if args.once else args.duration
        end = time.monotonic() + limit if limit > 0 else math.inf
        live = Live(render(board, title), console=console, refresh_per_second=4,
                    transient=False) if console.is_terminal and not args.once else None
        if live is not None:
            live.start()
        try:
            while rclpy.ok() and not stop.is_set() and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.1)
                if fresh():
                    if args.once:
                        break
                    if live is not None:
                        live.update(render(board, title))
        finally:
            if live is not None:
                live.stop()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if args.once and not board.statuses:
        print(f'rotor-monitor alarms: no alarm array on {namespace or ""}/alarms within '
              f'{args.timeout:g} s (is the comparator running, in this ROS_DOMAIN_ID?)',
              file=sys.stderr)
        return 1
    if args.once or not console.is_terminal:
        board.finish()
        console.print(render(board, title))
        for line in board.stale_summary():
            console.print(line)
    return 0
