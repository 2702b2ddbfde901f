"""
``rotor-monitor demo``: a simulated rig run-up watched live by the whole node suite.

One process: the rig simulator sends CAN frames on a python-can virtual bus;
ingest_node decodes them (config/rig.dbc), model_node publishes the
predicted critical speeds, comparator_node raises the alarms and writes the
Rerun dashboard to ``demo.rrd``. The terminal shows the predicted critical
speeds, then every alarm level change and critical-speed event as the
run-up approaches, passes and dwells at them, then a summary. After the run
the bus traffic is saved as a bag (``demo_bag``, the ros2_socketcan frames
a CAN logger of the cell records) and replayed against the predictions
(``rotor-monitor replay``): ``demo_report/report.html`` shows where the
"true rig" had its critical speeds and how far the model is off. The default
profile (:data:`DEFAULT_PROFILE`, 75 s at real time) runs up at 150-170
rpm/s with a 15 s hold at one predicted critical speed (passes, one dwell
ERROR), then coasts down; the run ends by itself. DDS stays on this host
(shared memory, a random domain) unless the environment says otherwise.

The simulator, the three nodes and the terminal share one Python process
(the virtual CAN bus only connects buses in one process) and its GIL. So
the nodes run on one executor thread (every ready callback of a wake-up in
turn: the 100 Hz speed cannot starve the vibration callback) without
parameter services (less executor work per wake-up); the demo's
comparator uses :data:`DEMO_STALE_TIMEOUT_S` instead of the node's 1 s,
and the sender keeps its stamps within :data:`DEMO_MAX_LAG_S` of the wall
clock (it catches up by sending at once, and further behind it moves the
run on: a pause, see :func:`~rotor_monitor.commands.simulate.send_frames`), so
a loaded machine's lag is not reported as stale data, and stale data is
not hidden either. After the last frame the demo waits for the monitor to
work through what was sent (:func:`wait_for_progress`: done, or nothing
moved for :data:`DEMO_IDLE_S`), never for a fixed time: on a loaded PC the
nodes lag the sender. The summary says how late the sending ran and how often
it moved on, how old the analysed data was, and every STALE period (count,
total, longest) of each source after its data had come.
"""
import argparse
import os
import random
import shutil
import subprocess
import sys
import threading
import time
from typing import Any, Callable, TextIO, TYPE_CHECKING

if TYPE_CHECKING:  # the command imports its heavy parts when it runs
    import can
    from rotor_monitor.ingest.can_codec import ChannelMap
    from rotor_monitor.records import Prediction

# Keep DDS and Rerun on this host unless the user set them (read at rclpy.init).
HOST_ONLY = {
    'FASTDDS_BUILTIN_TRANSPORTS': 'SHM',
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
    'TELEMETRY_ENABLED': 'false',
    'RERUN_TELEMETRY_ENABLED': 'false',
}


# Run-up to the example rig's 1x critical of mode 3 (1747 rpm), hold there 15 s (longer than the
# 10 s dwell time: ERROR), on to 6000 rpm at 170 rpm/s (passes), coast down at 167 rpm/s.
DEFAULT_PROFILE = ('runup:1000:1747:5s,steady:1747:15s,runup:1747:6000:25s,'
                   'coastdown:6000:1000:30s')
# The one-process demo's sender may lag the wall clock by a second or two under CPU load.
DEMO_STALE_TIMEOUT_S = 3.0
# Further behind, the sender moves the run on (a pause) instead of sending old stamps: a third
# of the stale timeout leaves room for a vibration block's length and the monitor's own delay.
DEMO_MAX_LAG_S = DEMO_STALE_TIMEOUT_S / 3.0
# After the run, the demo gives up waiting for the monitor once nothing it counts (frames
# ingested, blocks analysed, speed samples received, alarms shown) moved for this long.
DEMO_IDLE_S = 10.0


def register(subparsers: Any) -> None:
    """Add the ``demo`` sub-command."""
    from rotor_monitor.commands.simulate import add_simulation_arguments
    from rotor_monitor.sim.simulator import PROFILE_HELP
    parser = subparsers.add_parser(
        'demo', help='simulated run-up through the critical speeds, watched live',
        description='A simulated rig run-up watched live by the whole node suite, then '
                    'replayed into a post-test report.')
    add_simulation_arguments(parser)
    parser.add_argument('--profile', default=DEFAULT_PROFILE,
                        help=f'speed profile: {PROFILE_HELP} (default {DEFAULT_PROFILE})')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed: 1 = real time (default), 2 = twice as fast')
    parser.add_argument('--rrd', default='demo.rrd', help='dashboard file (default demo.rrd)')
    parser.add_argument('--bag', default='demo_bag',
                        help='save the bus traffic to this bag directory (default demo_bag)')
    parser.add_argument('--report', default='demo_report',
                        help='post-test replay report directory (default demo_report)')
    parser.add_argument('--no-report', action='store_true',
                        help='no bag and no post-test replay')
    parser.add_argument('--no-viewer', action='store_true',
                        help='never open the Rerun viewer, even with a display')
    parser.set_defaults(func=handler)


def display_available() -> bool:
    """Return whether a graphical display is there to open the Rerun viewer on."""
    return bool(os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')) and \
        not os.environ.get('CI')


def print_critical_speeds(prediction: 'Prediction', out: TextIO | None = None) -> None:
    """Print the predicted critical speeds as a table (rpm, Hz, order, mode, margins)."""
    out = sys.stdout if out is None else out  # at the call: a redirected stdout is used
    print(f'Predicted critical speeds of {prediction.rig!r} '
          f'({len(prediction.critical_speeds)}):', file=out)
    print(f'  {"rpm":>7} {"Hz":>7} {"order":>5}  {"mode":<24} {"req. margin %":>13}',
          file=out)
    for c in sorted(prediction.critical_speeds, key=lambda c: c.rpm):
        mode = f'{c.mode_index} {c.family} {c.whirl}'
        print(f'  {c.rpm:7.0f} {c.frequency_hz:7.1f} {c.order:5g}  {mode:<24} '
              f'{c.required_margin_pct:13.1f}', file=out)
    out.flush()


def wait_for_progress(done: Callable[[], bool], progress: Callable[[], object],
                      idle_s: float = DEMO_IDLE_S, poll_s: float = 0.05) -> bool:
    """
    Wait until ``done()``; give up once ``progress()`` stayed the same for ``idle_s`` s.

    ``progress`` returns anything comparable (e.g. a tuple of counts) that
    changes while the work goes on, so a slow machine only makes this
    slower. Returns ``done()`` at the end.
    """
    last, since = progress(), time.monotonic()
    while not done():
        time.sleep(poll_s)
        now, current = time.monotonic(), progress()
        if current != last:
            last, since = current, now
        elif now - since > idle_s:
            break
    return done()


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before the run, a --bag or --report the post-test replay could not write."""
    from pathlib import Path

    from rotor_model.errors import RotorModelError
    if args.no_report:
        return
    bag, report = Path(args.bag), Path(args.report)
    if bag.exists() and not (bag / 'metadata.yaml').is_file():
        raise RotorModelError(f'--bag {bag}: exists and is not a bag (an earlier demo bag is '
                              'replaced, nothing else); give another directory')
    if report.exists() and not report.is_dir():
        raise RotorModelError(f'--report {report}: exists and is not a directory')


def handler(args: argparse.Namespace) -> int:
    """Run the demo; return 0 when it ran to the end."""
    check_outputs(args)
    for key, value in HOST_ONLY.items():
        os.environ.setdefault(key, value)
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rotor_monitor.alarms.console import AlarmBoard, format_change, watch
    from rotor_monitor.commands.simulate import (
        build_simulation,
        ingest_parameters,
        open_bus,
        Pacing,
        send_frames,
    )
    from rotor_monitor.ingest.pump import RUNNING
    from rotor_monitor.ros.comparator_node import ComparatorNode
    from rotor_monitor.ros.ingest_node import IngestNode
    from rotor_monitor.ros.messages import (
        OVERALL_QOS,
        stamp_to_ns,
        TOPIC_OVERALL,
        TOPIC_SPEED,
        TOPIC_VIBRATION,
    )
    from rotor_monitor.ros.model_node import ModelNode
    from rotor_monitor.sim.simulator import run_frames

    simulator, codec, channel_map = build_simulation(args)
    print(f'Simulating {simulator.config.rig!r}: profile {args.profile}, true rig stiffness '
          f'{simulator.truth_perturb:+.1%} against the model, seed {args.seed}', flush=True)
    run = simulator.synthesize(args.profile)
    channel = f'rotor-monitor-demo-{os.getpid()}'
    rrd = os.path.abspath(args.rrd)
    rclpy.init()
    nodes: list[Node] = []  # destroyed in reverse order
    # One executor thread: it runs every ready callback of a wake-up in turn. With several
    # threads, the comparator's busy (mutually exclusive) callback group made them skip its
    # vibration callback while 100 Hz speed messages kept it busy: vibration went stale.
    executor = SingleThreadedExecutor()
    # No parameter services in this one-process demo: rclpy's executor rescans every
    # service of every node on each wake-up (most of the CPU of the process).
    lean: dict[str, Any] = {'start_parameter_services': False}
    try:
        model = ModelNode(**lean, parameter_overrides=[
            Parameter('config', value=os.path.abspath(args.config))])
        nodes.append(model)
        print_critical_speeds(model.prediction)
        # Alarms every 0.1 s so the terminal sees each critical-speed event of a fast run-up.
        comparing = ComparatorNode(**lean, parameter_overrides=[
            Parameter('rerun_save_path', value=rrd), Parameter('alarm_period_s', value=0.1),
            Parameter('stale_timeout_s', value=DEMO_STALE_TIMEOUT_S)])
        nodes.append(comparing)
        ingest = IngestNode(**lean, parameter_overrides=[
            Parameter('channel', value=channel), Parameter('fd', value=True),
            *[Parameter(k, value=v) for k, v in ingest_parameters(channel_map).items()]])
        nodes.append(ingest)
        listener = rclpy.create_node('demo_terminal', **lean)
        nodes.append(listener)
        board, start = AlarmBoard(), [time.time_ns()]
        watch(listener, board, lambda change: print(format_change(change, start[0]),
                                                    flush=True))
        # How old the data is when the monitor has analysed it (wall clock - message time).
        age = {'max_s': 0.0}

        def on_overall(msg):
            age['max_s'] = max(age['max_s'], (time.time_ns() - stamp_to_ns(msg.header.stamp))
                               / 1e9)
        listener.create_subscription(DiagnosticArray, TOPIC_OVERALL, on_overall, OVERALL_QOS)
        for node in nodes:
            executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        # Before the first frame: the prediction, the ingest's bus open (a virtual bus gives a
        # frame only to the buses open when it is sent) and the data topics matched at both
        # ends (a message published before is lost): on a loaded PC these take seconds.
        data = (TOPIC_SPEED, TOPIC_VIBRATION)
        subscriptions = [s for s in comparing.subscriptions
                         if s.topic_name.rsplit('/', 1)[-1] in data]
        wait_for_progress(
            lambda: comparing.comparator.prediction is not None and ingest.pump is not None
            and ingest.pump.state == RUNNING
            and all(p.get_subscription_count() for p in (ingest.speed_pub, ingest.vibration_pub))
            and all(s.get_publisher_count() for s in subscriptions), lambda: None, idle_s=30.0)
        frames = run_frames(run, codec, 0.0, simulator.config)
        print(f'Run-up: {len(frames)} CAN frames over '
              f'{run.profile.duration_s / max(args.rate, 1e-9):.0f} s on virtual bus '
              f'{channel!r}; alarms as they happen:', flush=True)
        start[0] = time.time_ns()
        bus = open_bus(f'virtual:{channel}')
        pacing = Pacing()
        try:
            sent = send_frames(bus, frames, args.rate, max_lag_s=DEMO_MAX_LAG_S, pacing=pacing)
        finally:
            bus.shutdown()
        counters = ingest.pump.counters
        comparator = comparing.comparator
        speed = comparing.counters[TOPIC_SPEED]
        # The nodes work through the sent frames at their own pace (on a loaded PC they lag
        # the sender by seconds): wait until all is analysed, then for the alarms after that.
        wait_for_progress(
            lambda: counters.frames >= sent and comparator.blocks_processed >= counters.blocks
            and speed.received >= counters.speed_samples,
            lambda: (counters.frames, comparator.blocks_processed, speed.received))
        analysed_ns = time.time_ns()
        wait_for_progress(lambda: (board.last_stamp_ns or 0) > analysed_ns,
                          lambda: board.last_stamp_ns)
        board.finish()
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    print(f'\nDone: {counters.frames} frames ingested ({counters.dropped} dropped, '
          f'{counters.sequence_gaps} gaps), {counters.blocks} vibration blocks, '
          f'{comparator.blocks_processed} analysed, {counters.speed_samples} speed samples, '
          f'{speed.received} analysed; {board.changes} alarm level changes.')
    print(f'Timing: the simulator {pacing.text()}; the monitor analysed data up to '
          f'{age["max_s"]:.1f} s old (analysis window centre to wall clock); stale timeout '
          f'{DEMO_STALE_TIMEOUT_S:g} s.')
    stale = board.stale_summary()
    print('STALE periods after data had come:' + ('' if stale else ' none'))
    for line in stale:
        print(f'  {line}')
    from rotor_monitor.records import LEVEL_NAMES
    for source, level in sorted(board.worst.items()):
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
    if not args.no_report:
        post_test_replay(args, frames[:sent], channel_map)
    return 0


def post_test_replay(args: argparse.Namespace, frames: 'list[can.Message]',
                     channel_map: 'ChannelMap') -> None:
    """Save the sent frames as a bag (as a CAN logger would) and replay it into a report."""
    from pathlib import Path

    from rotor_monitor.commands.replay import print_summary
    from rotor_monitor.commands.simulate import ingest_parameters
    from rotor_monitor.offline.replay import replay, ReplaySettings
    from rotor_monitor.offline.report import write_report
    from rotor_monitor.ros.bag_writer import BagRecorder
    bag, outdir = Path(args.bag).resolve(), Path(args.report).resolve()
    if bag.exists():
        shutil.rmtree(bag)  # the bag of an earlier demo run (check_outputs allowed only that)
    with BagRecorder(bag, 'mcap') as recorder:
        for msg in frames:
            recorder.write(msg)
    print(f'\nBus traffic saved as the bag {bag} ({len(frames)} frames); replaying it against '
          'the predictions:', flush=True)
    params = ingest_parameters(channel_map)
    settings = ReplaySettings(
        speed_channels=tuple(params['speed_channels']),
        vibration_channels=tuple(params['vibration_channels']),
        sample_rate_hz=params['sample_rate'], rerun_path=str(outdir / 'replay.rrd'))
    result = replay(bag, args.config, settings)
    print_summary(write_report(result, outdir, parallel=settings.parallel), outdir)
