"""
End to end: simulator -> virtual CAN -> ingest_node -> comparator_node alarms.

The example rig's 1x critical speeds come from model_node; a simulated
run-up through some of them must raise the critical-speed proximity alarm
for each (recognised as a run-up pass, never a dwell trip), and a run that
stays between the margins must raise none. Frames go over the python-can
virtual bus with their sample-clock time stamps, as fast as the monitor takes
them (:func:`send_acknowledged`): every wait is on work done, never on the
wall clock, so a loaded machine makes a run slower, not different.
"""
import json
import re
import threading
import time

import can
from diagnostic_msgs.msg import DiagnosticArray
import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from rotor_monitor.alarms import separation_pct
from rotor_monitor.analysis.prediction import compute_prediction
from rotor_monitor.cli import main as cli_main
from rotor_monitor.commands import demo
from rotor_monitor.commands.demo import wait_for_progress
from rotor_monitor.commands.simulate import ingest_parameters, open_bus
from rotor_monitor.ingest.can_codec import RigCodec
from rotor_monitor.ingest.pump import FINISHED, IngestPump, RUNNING
from rotor_monitor.records import ERROR, OK, STALE, WARN
from rotor_monitor.ros import messages
from rotor_monitor.ros.comparator_node import ComparatorNode
from rotor_monitor.ros.ingest_node import IngestNode
from rotor_monitor.ros.model_node import ModelNode
from rotor_monitor.shipped import config_path
from rotor_monitor.sim.simulator import channel_map_for, RigSimulator, run_frames

pytestmark = [pytest.mark.ros, pytest.mark.slow]
RIG = config_path('example_rig.yaml')
# A wait fails only when nothing it watches moved for this long (s): load only slows a run.
IDLE_S = 60.0
# How far (messages) the sender may run ahead of the monitor, well inside the topic queues
# (SPEED_QOS 50): 60 frames hold ~10 tach frames, read and published by the ingest at once.
MAX_BACKLOG = {'frames': 60, 'speed': 20, 'vibration': 10}


@pytest.fixture(scope='module')
def simulator():
    """Return the simulated example rig (+5 % stiffness), 4096 Hz accelerometers."""
    return RigSimulator(RIG, truth_perturb=0.05, sample_rate_hz=4096.0, seed=11)


@pytest.fixture
def ros(dds_env):
    """Yield a multi-threaded executor spinning in the background."""
    rclpy.init()
    executor = MultiThreadedExecutor(num_threads=3)
    thread = threading.Thread(target=executor.spin, daemon=True)
    nodes = []
    yield executor, thread, nodes
    executor.shutdown()
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()


def bands(prediction):
    """
    Return the margin band (low rpm, high rpm, critical) of every critical speed.

    API 684 margins are a percentage of the running speed N (alarms.separation_pct):
    N is inside margin m when N_c / (1 + m) <= N <= N_c / (1 - m).
    """
    out = []
    for c in prediction.critical_speeds:
        m = c.required_margin_pct / 100.0
        low, high = c.rpm / (1.0 + m), c.rpm / (1.0 - m)
        assert separation_pct(low, c.rpm) == pytest.approx(-100 * m)
        assert separation_pct(high, c.rpm) == pytest.approx(100 * m)
        out.append((low, high, c))
    return sorted(out, key=lambda band: band[0])


def backlog(ingest, comparator, sent):
    """
    Return what the monitor has not taken yet: {'frames', 'speed', 'vibration': count}.

    The frames on the virtual bus that ``ingest`` has not read (of ``sent``), and the speed
    samples and vibration blocks it published that ``comparator`` has not processed.
    """
    counters = ingest.pump.counters
    return {'frames': sent - counters.frames,
            'speed': counters.speed_samples - comparator.counters[messages.TOPIC_SPEED].received,
            'vibration': counters.blocks - comparator.comparator.blocks_processed}


def backlog_text(ingest, comparator, sent):
    """Return the backlog in words, with what was sent and published (a failure message)."""
    counters = ingest.pump.counters
    return (f'behind by {backlog(ingest, comparator, sent)} after {sent} frames sent, '
            f'{counters.speed_samples} speed samples and {counters.blocks} blocks published')


def matched(end):
    """Return whether a publisher or subscription has matched the other end of its topic."""
    count = end.get_subscription_count if hasattr(end, 'get_subscription_count') else \
        end.get_publisher_count
    return count() > 0


def progress(ingest, comparator):
    """Return the counts that move while the monitor works (see :func:`backlog`)."""
    return (ingest.pump.counters.frames, comparator.counters[messages.TOPIC_SPEED].received,
            comparator.comparator.blocks_processed)


def send_acknowledged(bus, frames, ingest, comparator):
    """
    Send ``frames`` with their sample-clock stamps from now on, as fast as the monitor takes them.

    The sender waits while the monitor lags by more than MAX_BACKLOG, a part of each queue
    (SPEED_QOS keeps 50 samples, VIBRATION_QOS 100 blocks; the oldest are dropped beyond), so
    a loaded machine makes the run slower, never lossy. Fails when nothing moves for IDLE_S.
    """
    shift = time.time() - frames[0].timestamp

    def caught_up(sent):
        return all(n <= MAX_BACKLOG[k] for k, n in backlog(ingest, comparator, sent).items())

    for sent, msg in enumerate(frames):
        if not caught_up(sent):
            assert wait_for_progress(lambda sent=sent: caught_up(sent),
                                     lambda: progress(ingest, comparator), IDLE_S, poll_s=0.005), \
                backlog_text(ingest, comparator, sent)
        msg.timestamp += shift
        bus.send(msg)


def run_through_nodes(ros, simulator, profile, channel):
    """Run ``profile`` through model, ingest and comparator nodes; return what they said."""
    executor, thread, nodes = ros
    # A namespace per run (one test cell each) keeps latched alarms of other runs out.
    model = ModelNode(namespace=channel, parameter_overrides=[
        Parameter('config', value=RIG), Parameter('orders', value=[1.0]),
        Parameter('n_modes', value=8)])
    # The run goes as fast as the monitor takes it, so its stamps and the wall clock part:
    # staleness (tested in test_nodes) must not cut the stays short.
    comparator = ComparatorNode(namespace=channel, parameter_overrides=[
        Parameter('alarm_period_s', value=0.05), Parameter('stale_timeout_s', value=600.0)])
    map_params = ingest_parameters(channel_map_for(simulator.config, 'ACCEL_FD', 4096.0))
    ingest = IngestNode(namespace=channel, parameter_overrides=[
        Parameter('channel', value=channel), Parameter('fd', value=True),
        *[Parameter(k, value=v) for k, v in map_params.items()]])
    listener = rclpy.create_node('alarm_listener', namespace=channel)
    nodes.extend((model, comparator, ingest, listener))
    alarms = []
    # ALARM_QOS with a deep history: a listener that is late to take them keeps every array.
    listener.create_subscription(DiagnosticArray, messages.TOPIC_ALARMS, alarms.append,
                                 QoSProfile(depth=10_000, history=messages.ALARM_QOS.history,
                                            reliability=messages.ALARM_QOS.reliability,
                                            durability=messages.ALARM_QOS.durability))
    for node in (model, comparator, ingest, listener):
        executor.add_node(node)
    thread.start()
    # Before the first frame: the ingest's bus must be open (a virtual bus delivers a frame
    # only to the buses open when it is sent) and its topics matched (a sample published
    # before is lost).
    data = [ingest.speed_pub, ingest.vibration_pub] + [
        s for s in comparator.subscriptions
        if s.topic_name.rsplit('/', 1)[-1] in (messages.TOPIC_SPEED, messages.TOPIC_VIBRATION)]
    assert wait_for_progress(
        lambda: comparator.comparator.prediction is not None and ingest.pump.state == RUNNING
        and all(matched(end) for end in data),
        lambda: (comparator.comparator.prediction is None, ingest.pump.state),
        IDLE_S), 'no prediction reached the comparator, or the ingest is not ready'
    run = simulator.synthesize(profile)
    codec = RigCodec.from_file(config_path('rig.dbc'),
                               channel_map_for(simulator.config, 'ACCEL_FD', 4096.0))
    frames = run_frames(run, codec, 0.0, simulator.config)
    speed = comparator.counters[messages.TOPIC_SPEED]
    bus = open_bus(f'virtual:{channel}')
    try:
        send_acknowledged(bus, frames, ingest, comparator)
        assert wait_for_progress(
            lambda: not any(backlog(ingest, comparator, len(frames)).values()),
            lambda: progress(ingest, comparator), IDLE_S), \
            backlog_text(ingest, comparator, len(frames))
    finally:
        bus.shutdown()
    assert speed.received == ingest.pump.counters.speed_samples, 'speed samples were lost'
    # The next alarms heartbeats (alarm_period_s 0.05) carry the final state.
    seen = len(alarms)
    assert wait_for_progress(lambda: len(alarms) >= seen + 2, lambda: len(alarms), IDLE_S)
    statuses = [s for msg in alarms for s in messages.decode_alarms(msg)[1]
                if s.source == 'critical_speed']
    return model.prediction, statuses, ingest.pump.counters, comparator.comparator


def test_run_up_through_critical_speeds_raises_each_proximity_alarm(ros, simulator):
    """Every 1x critical passed on the run-up is named inside its margin, then as passed."""
    start, end = 1000.0, 3600.0
    prediction, statuses, counters, comparator = run_through_nodes(
        ros, simulator, f'runup:{start:g}:{end:g}:10s', 'e2e_runup')
    passed = [c for low, high, c in bands(prediction) if start < low and high < end]
    assert len(passed) >= 3
    assert counters.dropped == 0 and counters.sequence_gaps == 0 and counters.blocks > 0
    assert comparator.blocks_processed > 0
    assert {s.level for s in statuses} >= {WARN}
    assert ERROR not in {s.level for s in statuses}
    text = ' '.join(s.message + ' ' + s.values.get('last_event', '') for s in statuses)
    for critical in passed:
        assert f'critical speed {critical.rpm:.0f} rpm' in text
    events = {s.values.get('last_event', '') for s in statuses}
    assert any(e.startswith('run-up through critical speed') for e in events)


def test_run_between_the_margins_raises_no_proximity_alarm(ros, simulator):
    """A steady-ish run in the widest gap between the margins never leaves OK."""
    edges = bands(compute_prediction(RIG, orders=[1.0], n_modes=8))
    gaps = [(high, low_next) for (_, high, _), (low_next, _, _) in zip(edges, edges[1:])
            if low_next - high > 250.0 and high > 1000.0]
    assert gaps, 'the example rig has no 250 rpm gap between its 1x margins'
    low, high = max(gaps, key=lambda g: g[1] - g[0])
    middle = 0.5 * (low + high)
    prediction, statuses, counters, _ = run_through_nodes(
        ros, simulator, f'runup:{middle - 60:.0f}:{middle + 60:.0f}:6s', 'e2e_away')
    assert bands(prediction) == edges
    assert counters.speed_samples > 0
    levels = {s.level for s in statuses}
    assert OK in levels and levels <= {OK, STALE}
    events = {s.values.get('last_event') for s in statuses} - {'', None}
    assert not events


def test_demo_runs_to_the_end_and_writes_the_dashboard(dds_env, tmp_path, capsys,
                                                       monkeypatch):
    """
    ``rotor-monitor demo`` (short, 4x): critical speeds, live alarms, demo.rrd, exit 0.

    The ingest lags the sender by seconds, as on a loaded PC: the demo must still analyse
    every frame it sent before it ends (it used to stop 1.5 s after the last frame, whatever
    was left, and lost the last events).
    """
    handle = IngestPump._handle

    def in_real_time(pump, item):
        # Each frame no earlier than its stamp (the wall time it had at 1x): the sender ends
        # after 1 s, the ingest ~3 s later.
        if isinstance(item, can.Message):
            time.sleep(max(0.0, item.timestamp - time.time()))
        handle(pump, item)

    monkeypatch.setattr(IngestPump, '_handle', in_real_time)
    # A monitor that lags the wall clock goes STALE (its own tests): not the point here.
    monkeypatch.setattr(demo, 'DEMO_STALE_TIMEOUT_S', 600.0)
    rrd = tmp_path / 'demo.rrd'
    bag, report = tmp_path / 'demo_bag', tmp_path / 'demo_report'
    args = ['demo', '--profile', 'runup:800:1700:4s', '--rate', '4', '--rrd', str(rrd),
            '--no-viewer', '--bag', str(bag), '--report', str(report)]
    status = cli_main(args)
    out = capsys.readouterr().out
    said = '\n'.join(line for line in out.splitlines()
                     if line.startswith(('[', 'Done', 'Timing', 'STALE')))
    assert status == 0
    assert 'Predicted critical speeds' in out and 'critical_speed at' in out, said
    assert 'EVENT run-up through critical speed' in out, said
    assert '0 dropped, 0 gaps' in out and rrd.stat().st_size > 0
    sent = int(re.search(r'Run-up: (\d+) CAN frames', out).group(1))
    done = re.search(r'Done: (\d+) frames ingested .*?, (\d+) vibration blocks, (\d+) analysed',
                     out)
    assert int(done.group(1)) == sent and done.group(2) == done.group(3) != '0', done.group(0)
    # The post-test replay of the saved bus traffic: the report of the run.
    assert (bag / 'metadata.yaml').is_file() and (report / 'report.html').is_file()
    with open(report / 'summary.json') as stream:
        summary = json.load(stream)
    assert summary['replay']['data_s'] > 3.5 and summary['coverage']['vibration_blocks'] > 0
    assert f'report: {report / "report.html"}' in out


def test_ingest_node_replays_a_log_with_sim_time_and_reports_health(ros, simulator, tmp_path):
    """The shipped params file + a CAN log: all blocks published, /clock follows, health OK."""
    executor, thread, nodes = ros
    run = simulator.synthesize('runup:1000:1200:2s')
    codec = RigCodec.from_file(config_path('rig.dbc'),
                               channel_map_for(simulator.config, 'ACCEL_FD', 4096.0))
    frames = run_frames(run, codec, 1767225600.0, simulator.config)
    path = tmp_path / 'run.log'
    with can.Logger(str(path)) as logger:
        for msg in frames[:500] + [can.Message(arbitration_id=0x7E0, is_extended_id=False,
                                               data=bytes(8))] + frames[500:]:
            logger.on_message_received(msg)
    ingest = IngestNode(namespace='e2e_log', cli_args=[
        '--ros-args', '--params-file', config_path('ingest_node.yaml')], parameter_overrides=[
        Parameter('source', value='auto'), Parameter('path', value=str(path)),
        Parameter('replay_rate', value=0.0), Parameter('publish_clock', value=True),
        Parameter('diagnostics_period', value=0.2), Parameter('autostart', value=False)])
    listener = rclpy.create_node('log_listener', namespace='e2e_log')
    got = {'vibration': [], 'clock': [], 'diagnostics': []}
    listener.create_subscription(messages.topic_class(messages.TOPIC_VIBRATION),
                                 messages.TOPIC_VIBRATION,
                                 got['vibration'].append, messages.VIBRATION_QOS)
    listener.create_subscription(Clock, '/clock', got['clock'].append, 10)
    listener.create_subscription(DiagnosticArray, '/diagnostics', got['diagnostics'].append, 10)
    nodes.extend((ingest, listener))
    for node in nodes:
        executor.add_node(node)
    thread.start()
    # A replay as fast as possible starts once this listener is matched (not after a delay).
    assert wait_for_progress(lambda: all(
        publisher.get_subscription_count() for publisher in (
            ingest.vibration_pub, ingest.clock_pub, ingest.diagnostics_pub)),
        lambda: None, IDLE_S), 'the listener did not match the ingest topics'
    assert ingest.trigger_configure() == TransitionCallbackReturn.SUCCESS
    ingest.trigger_activate()
    assert wait_for_progress(
        lambda: ingest.pump.done and got['diagnostics'] and
        'finished' in got['diagnostics'][-1].status[0].message,
        lambda: (ingest.pump.counters.frames, len(got['vibration']), len(got['diagnostics'])),
        IDLE_S)
    assert ingest.pump.state == FINISHED and ingest.params['block_size'] == 1024
    samples = sum(messages.decode_vibration(m).samples.shape[0] for m in got['vibration'])
    assert samples == (run.t_s.size // 31) * 31
    clock = [messages.stamp_to_ns(m.clock) * 1e-9 for m in got['clock']]
    assert clock and 1767225600.0 <= clock[0] and clock[-1] <= 1767225600.0 + 2.0
    health = got['diagnostics'][-1].status[0]
    values = {kv.key: kv.value for kv in health.values}
    assert values['unknown_id'] == '1' and values['last_fault'].startswith('frame id 0x7E0')
    assert values['frames'] == str(len(frames) + 1) and values['sequence_gaps'] == '0'


def test_demo_refuses_outputs_it_cannot_write_before_the_run(tmp_path, capsys):
    """A --bag that is not a demo bag, or a --report that is a file: exit 2 at once, one line."""
    other = tmp_path / 'notes'
    other.mkdir()
    (other / 'keep.txt').write_text('mine')
    assert cli_main(['demo', '--bag', str(other), '--no-viewer']) == 2
    assert 'exists and is not a bag' in capsys.readouterr().err
    assert (other / 'keep.txt').read_text() == 'mine'
    report = tmp_path / 'report.html'
    report.write_text('x')
    assert cli_main(['demo', '--report', str(report), '--no-viewer']) == 2
    assert 'exists and is not a directory' in capsys.readouterr().err
