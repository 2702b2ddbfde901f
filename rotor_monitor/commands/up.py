"""
``rotor-monitor up --config CONFIG``: the whole node suite in one process.

For machines without ``ros2 launch``: model_node and comparator_node (and,
with ``--ingest``, the managed ingest_node, configured and activated here) share one
SingleThreadedExecutor. Options
map to node parameters; ``--params-file`` takes the usual ROS 2 YAML
(node-name sections, e.g. config/model_node.yaml), and ``--namespace``
puts every topic under the test cell's namespace.
"""
import argparse
import math
import os
import re
import sys
import time
from typing import Any

import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.validate_namespace import validate_namespace
from rotor_model.config import load_config
from rotor_model.errors import RotorModelError
from rotor_monitor.ros.diagnostics import rig_id_of
from rotor_monitor.ros.spin import init_with_stop_event


def register(sub: Any) -> None:
    """Add the ``up`` subcommand."""
    p = sub.add_parser('up', help='run model_node + comparator_node (+ ingest) in one process')
    p.add_argument('--config', required=True, help='rig config YAML (rotor_model format)')
    p.add_argument('--namespace', default='', help='ROS namespace of the test cell, e.g. /cell3')
    p.add_argument('--rig-id', default='',
                   help='short rig id, the hardware_id on /diagnostics (default: config stem)')
    p.add_argument('--params-file', action='append', default=[],
                   help='ROS 2 parameters YAML (repeatable; node-name sections)')
    p.add_argument('--use-sim-time', action='store_true', help='follow /clock (bag replay)')
    p.add_argument('--ingest', action='store_true', help='also run ingest_node (CAN/log/bag)')
    p.add_argument('--rerun-save', default='', metavar='RRD', help='save the dashboard .rrd')
    p.add_argument('--rerun-serve', action='store_true',
                   help='serve the dashboard over gRPC on 127.0.0.1')
    p.add_argument('--rerun-port', type=int, default=9876, help='gRPC port (default 9876)')
    p.add_argument('--rerun-spawn', action='store_true', help='spawn a local Rerun viewer')
    p.add_argument('--duration', type=float, default=0.0,
                   help='stop after this many seconds of wall time (0 = until Ctrl-C)')
    p.add_argument('--quiet', action='store_true',
                   help='do not print the alarm level changes (printed by default, one line '
                        'each: time, level, source, speed, message)')
    p.set_defaults(func=run)


def _node_kwargs(args, overrides):
    """Return the Node keyword arguments: namespace, params files, rig id, overrides."""
    cli_args = ['--ros-args']
    for path in args.params_file:
        if not os.path.isfile(path):
            raise ValueError(f'--params-file {path!r}: no such file')
        cli_args += ['--params-file', path]
    params = [Parameter('use_sim_time', value=True)] if args.use_sim_time else []
    overrides = {'rig_id': args.rig_id or rig_id_of(args.config), **overrides}
    params += [Parameter(name, value=value) for name, value in overrides.items()]
    return {'namespace': args.namespace, 'cli_args': cli_args, 'parameter_overrides': params}


def _one_line(exc):
    """Return an rclpy/rcl start-up error as one line (no C source positions)."""
    text = re.sub(r',? at /\S+:\d+', '', str(exc))
    return ' '.join(text.split())


def run(args: argparse.Namespace) -> int:
    """Check the config, start the nodes, spin until Ctrl-C or ``--duration``."""
    load_config(args.config)  # a bad config fails here with the field named, not in a node
    # Imported here so `rotor-monitor --help` works without a ROS middleware.
    from rotor_monitor.ros.comparator_node import ComparatorNode
    from rotor_monitor.ros.model_node import ModelNode
    stop = init_with_stop_event()
    nodes: list[Node] = []
    try:
        try:
            if args.namespace:
                validate_namespace(args.namespace if args.namespace.startswith('/')
                                   else '/' + args.namespace)
            # The comparator first: its parameters are refused at once, before the model's
            # prediction is computed (it gets the latched prediction all the same).
            nodes.append(ComparatorNode(**_node_kwargs(args, {
                'rerun_save_path': args.rerun_save, 'rerun_serve_grpc': args.rerun_serve,
                'rerun_grpc_port': args.rerun_port, 'rerun_spawn': args.rerun_spawn})))
            nodes.append(ModelNode(**_node_kwargs(args, {
                'config': os.path.abspath(args.config)})))
            if args.ingest:
                from rotor_monitor.ros.ingest_node import IngestNode
                ingest = IngestNode(**_node_kwargs(args, {'autostart': False}))
                nodes.append(ingest)
                # The lifecycle manager of this process: configure (DBC, channel map), then
                # activate (open the bus or file). A refused configuration stays on
                # /diagnostics, as a standalone ingest_node's.
                if ingest.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                    ingest.trigger_activate()
            if not args.quiet:
                from rotor_monitor.alarms.console import change_printer_node
                nodes.append(change_printer_node(args.namespace))
        except (ValueError, ParameterException, NameValidationException, RuntimeError) as exc:
            # A refused params file, value or namespace (rcl errors are RuntimeErrors): one
            # line and exit 2, as the standalone nodes.
            raise RotorModelError(_one_line(exc)) from None
        # One thread runs every ready callback of a wake-up in turn; rclpy's multi-threaded
        # executor starved the comparator's vibration callback behind 100 Hz speed messages.
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        end = time.monotonic() + args.duration if args.duration > 0 else math.inf
        failures = {}
        while rclpy.ok() and not stop.is_set() and time.monotonic() < end:
            try:
                executor.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as exc:  # noqa: B902 - one failed callback must not end the suite
                kind = type(exc).__name__
                failures[kind] = failures.get(kind, 0) + 1
                if failures[kind] == 1:
                    print(f'rotor-monitor up: a callback failed and was skipped ({kind}: '
                          f'{exc}); the suite runs on', file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            if hasattr(node, 'trigger_shutdown'):
                node.trigger_shutdown()  # managed ingest: close the bus or file first
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
