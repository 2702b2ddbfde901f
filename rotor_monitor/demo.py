"""
``rotor-monitor demo``: a simulated rig run-up watched live by the whole node suite.

One process: the rig simulator sends CAN frames on a python-can virtual bus;
ingest_node decodes them (config/rig.dbc), model_node publishes the
predicted critical speeds, comparator_node raises the alarms and writes the
Rerun dashboard to ``demo.rrd``. The terminal shows the predicted critical
speeds, then every alarm level change and critical-speed event as the
run-up approaches and passes them, then a summary. The run ends by itself
(about 60 s of run-up at real time by default). DDS stays on this host
(shared memory, a random domain) unless the environment says otherwise.
"""
import os
import random
import shutil
import subprocess
import sys
import threading
import time

# Keep DDS and Rerun on this host unless the user set them (read at rclpy.init).
HOST_ONLY = {
    'FASTDDS_BUILTIN_TRANSPORTS': 'SHM',
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
    'TELEMETRY_ENABLED': 'false',
    'RERUN_TELEMETRY_ENABLED': 'false',
}


# Summary order of the levels, least severe first (records: OK 0, WARN 1, ERROR 2, STALE 3).
SEVERITY = (0, 3, 1, 2)


def register(subparsers):
    """Add the ``demo`` sub-command."""
    from rotor_monitor.simulate_cmd import add_simulation_arguments
    parser = subparsers.add_parser(
        'demo', help='simulated run-up through the critical speeds, watched live',
        description=__doc__.split('\n\n')[0])
    add_simulation_arguments(parser)
    parser.add_argument('--profile', default='runup:1000:6000:60s',
                        help='speed profile (default runup:1000:6000:60s)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed: 1 = real time (default), 2 = twice as fast')
    parser.add_argument('--rrd', default='demo.rrd', help='dashboard file (default demo.rrd)')
    parser.add_argument('--no-viewer', action='store_true',
                        help='never open the Rerun viewer, even with a display')
    parser.set_defaults(func=handler)


def display_available():
    """Return whether a graphical display is there to open the Rerun viewer on."""
    return bool(os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')) and \
        not os.environ.get('CI')


class AlarmPrinter:
    """Print level changes and critical-speed events of the ``alarms`` topic."""

    def __init__(self, start_wall, out=sys.stdout):
        self.start_wall = start_wall
        self.out = out
        self.levels = {}
        self.last_event = ''
        self.changes = 0
        self.worst = {}
        self.lock = threading.Lock()

    def __call__(self, msg):
        """Handle one DiagnosticArray of the alarms topic."""
        from rotor_monitor.messages import decode_alarms
        from rotor_monitor.records import LEVEL_NAMES
        _, statuses = decode_alarms(msg)
        with self.lock:
            for status in statuses:
                rpm = status.values.get('speed_rpm', '')
                when = f'{time.monotonic() - self.start_wall:6.1f} s'
                if self.levels.get(status.source) != status.level:
                    self.levels[status.source] = status.level
                    self.worst[status.source] = max(
                        self.worst.get(status.source, status.level), status.level,
                        key=SEVERITY.index)
                    self.changes += 1
                    speed = f' at {rpm} rpm' if rpm else ''
                    print(f'[{when}] {LEVEL_NAMES[status.level]:5s} {status.source}{speed}: '
                          f'{status.message}', file=self.out, flush=True)
                event = status.values.get('last_event', '')
                if status.source == 'critical_speed' and event and event != self.last_event:
                    self.last_event = event
                    print(f'[{when}] EVENT {event}', file=self.out, flush=True)


def print_critical_speeds(prediction, out=sys.stdout):
    """Print the predicted critical speeds as a table (rpm, Hz, order, mode, margins)."""
    print(f'Predicted critical speeds of {prediction.rig!r} '
          f'({len(prediction.critical_speeds)}):', file=out)
    print(f'  {"rpm":>7} {"Hz":>7} {"order":>5}  {"mode":<24} {"req. margin %":>13}',
          file=out)
    for c in sorted(prediction.critical_speeds, key=lambda c: c.rpm):
        mode = f'{c.mode_index} {c.family} {c.whirl}'
        print(f'  {c.rpm:7.0f} {c.frequency_hz:7.1f} {c.order:5g}  {mode:<24} '
              f'{c.required_margin_pct:13.1f}', file=out)
    out.flush()


def handler(args):
    """Run the demo; return 0 when it ran to the end."""
    for key, value in HOST_ONLY.items():
        os.environ.setdefault(key, value)
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter
    from rotor_monitor.comparator_node import ComparatorNode
    from rotor_monitor.ingest_node import IngestNode
    from rotor_monitor.messages import ALARM_QOS, TOPIC_ALARMS
    from rotor_monitor.model_node import ModelNode
    from rotor_monitor.simulate_cmd import (
        build_simulation, ingest_parameters, open_bus, send_frames)
    from rotor_monitor.simulator import run_frames

    simulator, codec, channel_map = build_simulation(args)
    print(f'Simulating {simulator.config.rig!r}: profile {args.profile}, true rig stiffness '
          f'{simulator.truth_perturb:+.1%} against the model, seed {args.seed}', flush=True)
    run = simulator.synthesize(args.profile)
    channel = f'rotor-monitor-demo-{os.getpid()}'
    rrd = os.path.abspath(args.rrd)
    rclpy.init()
    nodes = []
    executor = MultiThreadedExecutor(num_threads=3)
    try:
        nodes.append(ModelNode(parameter_overrides=[
            Parameter('config', value=os.path.abspath(args.config))]))
        print_critical_speeds(nodes[0].prediction)
        # Alarms every 0.1 s so the terminal sees each critical-speed event of a fast run-up.
        nodes.append(ComparatorNode(parameter_overrides=[
            Parameter('rerun_save_path', value=rrd), Parameter('alarm_period_s', value=0.1)]))
        nodes.append(IngestNode(parameter_overrides=[
            Parameter('channel', value=channel), Parameter('fd', value=True),
            *[Parameter(k, value=v) for k, v in ingest_parameters(channel_map).items()]]))
        listener = rclpy.create_node('demo_terminal')
        nodes.append(listener)
        printer = AlarmPrinter(time.monotonic())
        listener.create_subscription(DiagnosticArray, TOPIC_ALARMS, printer, ALARM_QOS)
        for node in nodes:
            executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        end = time.monotonic() + 30.0
        while nodes[1].comparator.prediction is None and time.monotonic() < end:
            time.sleep(0.05)
        frames = run_frames(run, codec, 0.0, simulator.config)
        print(f'Run-up: {len(frames)} CAN frames over '
              f'{run.profile.duration_s / max(args.rate, 1e-9):.0f} s on virtual bus '
              f'{channel!r}; alarms as they happen:', flush=True)
        printer.start_wall = time.monotonic()
        bus = open_bus(f'virtual:{channel}')
        try:
            send_frames(bus, frames, args.rate)
        finally:
            bus.shutdown()
        time.sleep(1.5)
        counters = nodes[2].pump.counters
        comparator = nodes[1].comparator
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    print(f'\nDone: {counters.frames} frames ingested ({counters.dropped} dropped, '
          f'{counters.sequence_gaps} gaps), {counters.blocks} vibration blocks, '
          f'{comparator.blocks_processed} analysed; {printer.changes} alarm level changes.')
    from rotor_monitor.records import LEVEL_NAMES
    for source, level in sorted(printer.worst.items()):
        print(f'  worst {source}: {LEVEL_NAMES[level]}')
    print(f'Dashboard written to {rrd}')
    viewer = shutil.which('rerun') or os.path.join(os.path.dirname(sys.executable), 'rerun')
    if display_available() and not args.no_viewer and os.path.exists(viewer):
        subprocess.Popen([viewer, rrd], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
        print('Opened it in the Rerun viewer.')
    else:
        print(f'No display here: open it with `rerun {args.rrd}` on a machine with one, or in '
              f'a browser with `rerun --web-viewer --bind 127.0.0.1 {args.rrd}`.')
    if counters.frames == 0:
        print('rotor-monitor demo: no CAN frame reached the ingest node', file=sys.stderr)
        return 1
    return 0
