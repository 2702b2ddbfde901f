"""
The nodes with real rclpy over DDS shared memory (random domain from conftest).

In-process: latched predictions reach a late subscriber, a rejected parameter
keeps the last good prediction, the comparator node alarms on a dwell and
survives malformed messages. Separate process: ``rotor-monitor up`` under a
namespace serves the latched prediction and alarms to this process.

Every wait is on the condition the test needs (a message, a counter, a timer run), never
a fixed time: a loaded machine makes a test slower, not different. The timeouts are only
safety nets, and a failed wait says what did not arrive.
"""
import os
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from helpers import sample_prediction
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rerun.chunk import RrdReader
import ros_helpers
from ros_helpers import (
    Listener,
    PREDICTION_TOPICS,
    RIG,
    ROOT,
    SMALL_MODEL,
    spin_until,
    start_up,
    warns_at,
)
from rosgraph_msgs.msg import Clock
from rotor_monitor.cli import main as cli_main
from rotor_monitor.records import ERROR, OK, SpeedSample, STALE, VibrationBlock, WARN
from rotor_monitor.ros import messages
from rotor_monitor.ros.comparator_node import ComparatorNode
from rotor_monitor.ros.model_node import ModelNode
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros
ros = ros_helpers.ros  # rclpy on this session's private domain (pytest finds it by this name)
# Safety net (s) of a wait on a child process: its start (imports, prediction) on a loaded
# 2-core machine; the wait ends as soon as the condition holds, or when the child ends.
CHILD_WAIT_S = 180.0


def spin_while_alive(ros, proc, predicate, timeout_s=CHILD_WAIT_S):
    """Spin until ``predicate()``; False at once when the child ``proc`` ended, or at timeout."""
    return spin_until(ros, lambda: proc.poll() is not None or bool(predicate()),
                      timeout_s) and proc.poll() is None


def count_timer_runs(node, callback):
    """
    Count the runs of ``node``'s timer of ``callback`` (a bound method); return the count list.

    The executor reads ``timer.callback`` at every run, so the wrapper sees each one: a test
    that something did not happen waits for the periods it spans to have really run.
    """
    timer, = [t for t in node.timers if t.callback == callback]
    runs = []

    def counted():
        runs.append(None)
        callback()

    timer.callback = counted
    return runs


def test_late_subscriber_gets_latched_prediction_and_rejection_keeps_it(ros, tmp_path):
    """A subscriber started after the model node gets the prediction; bad updates are refused."""
    rig = tmp_path / 'rig.yaml'
    rig.write_text(open(RIG).read())
    model = ModelNode(parameter_overrides=[Parameter('config', value=str(rig)), *SMALL_MODEL[1:]])
    ros.add_node(model)
    first = model.prediction  # published by the constructor: every later subscriber is late
    assert first is not None and len(first.campbell.modes) == 4
    late = Listener(ros, 'late_dashboard', PREDICTION_TOPICS)
    assert spin_until(ros, lambda: all(late.got[t] for t in list(PREDICTION_TOPICS)[:2])), \
        'the late subscriber got no latched critical speeds and Campbell'
    got = messages.decode_prediction(late.got[messages.TOPIC_CRITICAL_SPEEDS][-1],
                                     late.got[messages.TOPIC_CAMPBELL][-1])
    assert [c.as_dict() for c in got.critical_speeds] == [
        c.as_dict() for c in first.critical_speeds]
    # Rejected: out of range (descriptor), unreadable config (validation callback).
    assert not model.set_parameters([Parameter('n_modes', value=0)])[0].successful
    result = model.set_parameters([Parameter('config', value=str(tmp_path / 'missing.yaml'))])[0]
    assert not result.successful and 'cannot read the rig config' in result.reason
    assert model.prediction is first and model.get_parameter('config').value == str(rig)
    status = model._prediction_status()
    assert status.level == WARN and 'last good prediction kept' in status.message
    # Accepted: new orders give a new latched prediction with only those order lines.
    assert model.set_parameters([Parameter('orders', value=[1.0])])[0].successful
    assert model.prediction is not first and model.prediction.campbell.orders == [1.0]
    assert spin_until(ros, lambda: len(late.got[messages.TOPIC_CAMPBELL]) == 2), \
        f'{len(late.got[messages.TOPIC_CAMPBELL])} Campbell messages, not 2 (the new orders)'
    _, = {c.order for c in model.prediction.critical_speeds}
    # A config file edit that breaks it is rejected too; the good prediction stays.
    good = model.prediction
    watches = count_timer_runs(model, model._watch_config)
    rig.write_text('rig: broken\nshafts: []\n')
    assert spin_until(ros, lambda: model.rejections == 2), \
        f'the broken config edit was not rejected: {model.rejections} rejections'
    assert model.prediction is good and 'at least one shaft' in model.last_rejection
    # The same broken file version is not retried every watch period: 3 more watches ran.
    seen = len(watches)
    assert spin_until(ros, lambda: len(watches) >= seen + 3), \
        f'the config watch ran {len(watches) - seen} times after the rejection, not 3'
    assert model.rejections == 2
    # Modes at the running speed follow the speed topic.
    pub = model.create_publisher(JointState, messages.TOPIC_SPEED, messages.SPEED_QOS)
    assert spin_until(ros, lambda: model.count_subscribers(messages.TOPIC_SPEED) > 0), \
        'the model node did not subscribe to the speed topic'
    pub.publish(messages.encode_speed(SpeedSample(5, ('xhd',), np.array([150.0]))))
    assert spin_until(ros, lambda: late.got[messages.TOPIC_MODES]), \
        'no modes at the running speed on model/modes'
    modes = messages.decode_modes(late.got[messages.TOPIC_MODES][-1])
    assert modes.speed_rpm == pytest.approx(150.0 * 60 / (2 * np.pi))
    np.testing.assert_allclose(modes.frequency_hz,
                               good.campbell.frequencies_at(modes.speed_rpm))


def test_comparator_node_alarms_on_dwell_and_survives_bad_data(ros, tmp_path):
    """Speed held inside a critical margin -> WARN then ERROR; malformed messages only counted."""
    rrd = str(tmp_path / 'cell.rrd')
    node = ComparatorNode(parameter_overrides=[
        Parameter('dwell_time_s', value=0.5), Parameter('stale_timeout_s', value=5.0),
        Parameter('nperseg', value=1024), Parameter('rerun_save_path', value=rrd)])
    ros.add_node(node)
    feeder = rclpy.create_node('feeder')
    ros.add_node(feeder)
    pub_cs, pub_camp = (feeder.create_publisher(messages.topic_class(topic), topic,
                                                messages.PREDICTION_QOS)
                        for topic in (messages.TOPIC_CRITICAL_SPEEDS, messages.TOPIC_CAMPBELL))
    pub_speed = feeder.create_publisher(JointState, messages.TOPIC_SPEED, messages.SPEED_QOS)
    pub_vib = feeder.create_publisher(messages.topic_class(messages.TOPIC_VIBRATION),
                                      messages.TOPIC_VIBRATION,
                                      messages.VIBRATION_QOS)
    alarms = Listener(ros, 'operator_screen', {
        messages.TOPIC_ALARMS: (DiagnosticArray, messages.ALARM_QOS),
        messages.TOPIC_OVERALL: (DiagnosticArray, messages.OVERALL_QOS),
        messages.TOPIC_DIAGNOSTICS: (DiagnosticArray, 10)})
    cs_msg, camp_msg = messages.encode_prediction_typed(sample_prediction(48.0))  # 2880 rpm +-10 %
    pub_cs.publish(cs_msg)
    pub_camp.publish(camp_msg)
    assert spin_until(ros, lambda: node.comparator.prediction is not None), \
        'the comparator got no prediction'
    bad = messages.encode_vibration_typed(VibrationBlock(0, 1000.0, ('a',), np.zeros((8, 1))))
    bad.sample_rate_hz = 0.0
    pub_vib.publish(bad)
    garbage = JointState(name=['engine', 'dyno'], velocity=[1.0])
    pub_speed.publish(garbage)
    assert spin_until(ros, lambda: node.counters['vibration'].malformed == 1
                      and node.counters['speed'].malformed == 1), \
        f'malformed not counted once each: {node.counters["vibration"].malformed} vibration, ' \
        f'{node.counters["speed"].malformed} speed'

    def critical_levels():
        return [messages.decode_alarms(m)[1][0].level for m in alarms.got['alarms']]

    def analysed():
        """Whether the dwell tripped ERROR and the blocks gave overall levels."""
        return ERROR in critical_levels() and node.comparator.blocks_processed > 10 \
            and bool(alarms.got['vibration/overall'])

    # Speed held at 2900 rpm (stamped now) and vibration blocks, fed until analysed().
    rng = np.random.default_rng(0)
    start_ns, k = feeder.get_clock().now().nanoseconds, 0
    end = time.monotonic() + 60.0  # a safety net: the loop ends once analysed()
    while not analysed() and time.monotonic() < end:
        now = feeder.get_clock().now().nanoseconds
        omega = 2900 * 2 * np.pi / 60
        pub_speed.publish(messages.encode_speed(SpeedSample(now, ('engine',), np.array([omega]))))
        pub_vib.publish(messages.encode_vibration_typed(VibrationBlock(  # contiguous 25 ms
            start_ns + k * 25_000_000, 10240.0, ('de_y',),
            rng.standard_normal((256, 1)).astype(np.float32))))
        k += 1
        for _ in range(5):
            ros.spin_once(timeout_sec=0.005)
    assert analysed(), f'after {k} blocks sent: levels {critical_levels()}, ' \
        f'{node.comparator.blocks_processed} blocks analysed, ' \
        f'{len(alarms.got["vibration/overall"])} overall levels'
    levels = critical_levels()
    assert levels.index(WARN) < levels.index(ERROR)
    last = messages.decode_alarms(alarms.got['alarms'][-1])[1]
    critical = last[0]
    assert critical.source == 'critical_speed' and 'dwelling' in critical.message
    assert critical.values['first_out'] == 'alert,danger'
    assert node.internal_errors == 0 and node.comparator.blocks_processed > 10
    overall = messages.decode_overall(alarms.got['vibration/overall'][-1])
    assert overall[0].sensor == 'de_y' and overall[0].speed_rpm == pytest.approx(2900, rel=1e-6)
    # White noise of unit variance at 10.24 kHz: RMS in 10-1000 Hz = sqrt(990 / 5120).
    assert overall[0].acceleration_rms_m_s2 == pytest.approx(np.sqrt(990 / 5120), rel=0.15)
    assert OK in {s.level for s in last if s.source == 'vibration_level/de_y'}
    # Node health on /diagnostics counts the malformed vibration block.
    assert spin_until(ros, lambda: alarms.got['/diagnostics']), 'no node health on /diagnostics'
    health = {s.source: s for s in messages.decode_alarms(alarms.got['/diagnostics'][-1])[1]}
    vib = health['/comparator_node: input vibration']
    assert vib.level == WARN and vib.values['malformed'] == '1' and 'sample_rate_hz' in vib.message
    # The dashboard (.rrd sink) got the alarm log of the same run.
    ros.remove_node(node)
    node.destroy_node()
    texts = [str(row) for chunk in RrdReader(rrd).stream() if chunk.entity_path == '/alarms/log'
             for row in chunk.to_record_batch().column('TextLog:text').to_pylist()]
    assert any('dwelling' in t for t in texts)


def test_comparator_node_staleness_follows_sim_time(ros):
    """With use_sim_time the speed goes STALE by /clock, not by the wall clock."""
    node = ComparatorNode(parameter_overrides=[Parameter('use_sim_time', value=True)])
    ros.add_node(node)
    feeder = rclpy.create_node('clock_feeder')
    ros.add_node(feeder)
    pub_clock = feeder.create_publisher(Clock, '/clock', 10)
    pub_speed = feeder.create_publisher(JointState, messages.TOPIC_SPEED, messages.SPEED_QOS)
    assert spin_until(ros, lambda: node.count_publishers('/clock') and
                      node.count_publishers(messages.TOPIC_SPEED)), \
        'the comparator did not match the /clock and speed publishers'

    def clock(sec):
        pub_clock.publish(Clock(clock=messages.ns_to_stamp(int(sec * 1e9))))
        return spin_until(ros, lambda: node.get_clock().now().nanoseconds == int(sec * 1e9))

    assert clock(100.0), 'the node clock did not follow /clock to 100 s'
    pub_speed.publish(messages.encode_speed(SpeedSample(int(100e9), ('engine',),
                                                        np.array([50.0]))))
    assert spin_until(ros, lambda: node.comparator.critical.level == OK), \
        f'speed level {node.comparator.critical.level}, not OK'
    # More wall time than the stale timeout passes at a frozen clock: not stale.
    stale_s = node.comparator.config.critical.stale_timeout_s
    frozen_until = time.monotonic() + stale_s + 0.5
    spin_until(ros, lambda: time.monotonic() > frozen_until, timeout_s=stale_s + 1.0)
    assert node.comparator.critical.level == OK
    assert clock(stale_s + 100.5), 'the node clock did not follow /clock'
    assert spin_until(ros, lambda: node.comparator.critical.level == STALE), \
        f'speed level {node.comparator.critical.level}, not STALE, {stale_s + 0.5} s of ' \
        '/clock after the last speed sample'


@pytest.mark.slow
def test_rotor_monitor_up_in_another_process(ros, tmp_path):
    """`rotor-monitor up` in a child process serves latched predictions and alarms under /cell3."""
    proc = start_up(tmp_path, '/cell3', 30)
    try:
        late = Listener(ros, 'cell3_dashboard', {
            **PREDICTION_TOPICS, messages.TOPIC_ALARMS: (DiagnosticArray, messages.ALARM_QOS)},
            namespace='/cell3')
        assert spin_while_alive(ros, proc, lambda: late.got['model/campbell']
                                and late.got['alarms']), \
            f'no latched prediction/alarms from the child process (exit status {proc.poll()})'
        camp, rig = messages.decode_campbell(late.got['model/campbell'][-1])
        assert rig == 'example 4 hp engine dynamometer rig' and len(camp.modes) == 4
        sources = [s.source for s in messages.decode_alarms(late.got['alarms'][-1])[1]]
        assert sources[0] == 'critical_speed' and 'model_drift' in sources
        # Running at a predicted critical speed: the child's comparator warns, naming it.
        critical = messages.decode_critical_speeds(late.got['model/critical_speeds'][-1])[0]
        assert warns_at(ros, late, critical, timeout_s=60.0), \
            f'the child did not warn at {critical.rpm:.0f} rpm'
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=CHILD_WAIT_S)
    assert 'published prediction' in out, out


def test_rotor_monitor_up_with_ingest_replays_a_can_log(ros, tmp_path):
    """`up --ingest`: a simulated CAN log at a critical speed reaches the comparator's alarms."""
    from rotor_model.config import load_config
    from rotor_monitor.commands.simulate import ingest_parameters
    from rotor_monitor.sim.simulator import channel_map_for
    import yaml
    critical_rpm = 1747.0     # the example rig's 1X critical of mode 3
    log = tmp_path / 'steady.log'
    assert cli_main(['simulate', '--config', RIG, '--profile', f'steady:{critical_rpm}:6s',
                     '--seed', '3', '--can-log', str(log)]) == 0
    ingest = {'source': 'auto', 'path': str(log), 'replay_rate': 1.0, 'publish_clock': True,
              **ingest_parameters(channel_map_for(load_config(RIG)))}
    params = tmp_path / 'ingest.yaml'
    params.write_text(yaml.safe_dump({'/**/ingest_node': {'ros__parameters': ingest}}))
    proc = start_up(tmp_path, '/cell4', 40, '--ingest', '--use-sim-time', '--params-file',
                    str(params))
    try:
        late = Listener(ros, 'cell4_screen', {
            messages.TOPIC_ALARMS: (DiagnosticArray, messages.ALARM_QOS),
            messages.TOPIC_OVERALL: (DiagnosticArray, messages.OVERALL_QOS)},
            namespace='/cell4')

        def warned_at_the_critical():
            for msg in late.got['alarms']:
                status = messages.decode_alarms(msg)[1][0]
                if status.level == WARN and f'{critical_rpm:.0f} rpm' in status.message:
                    return True
            return False

        assert spin_while_alive(ros, proc, warned_at_the_critical), \
            (f'no WARN at {critical_rpm:.0f} rpm (child exit status {proc.poll()}): ' +
             str([messages.decode_alarms(m)[1][0].message for m in late.got['alarms'][-3:]]))
        assert spin_while_alive(ros, proc, lambda: late.got['vibration/overall'], 60.0), \
            'no overall levels from the ingested vibration'
        levels = messages.decode_overall(late.got['vibration/overall'][-1])
        assert levels, 'empty overall levels'
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=CHILD_WAIT_S)
    assert 'Traceback' not in out, out


def test_shipped_parameter_files_and_launch_file(ros):
    """config/comparator_node.yaml loads into the node; the launch file compiles."""
    node = ComparatorNode(cli_args=['--ros-args', '--params-file',
                                    os.path.join(ROOT, 'config', 'comparator_node.yaml')])
    ros.add_node(node)
    assert node.get_parameter('band_high_hz').value == 1000.0
    assert node.comparator.config.level.alert == 4.5
    assert node.comparator.config.spectrum.nperseg == 4096
    # The model node reads its file too; a missing rig config is refused, the node stays up.
    model = ModelNode(cli_args=['--ros-args', '--params-file',
                                os.path.join(ROOT, 'config', 'model_node.yaml')],
                      parameter_overrides=[Parameter('config', value='missing_rig.yaml')])
    ros.add_node(model)
    assert model.get_parameter('n_speeds').value == 41
    assert model.get_parameter('modes_period_s').value == 0.1
    assert model.prediction is None and model._prediction_status().level == ERROR
    path = os.path.join(ROOT, 'launch', 'monitor.launch.py')
    with open(path) as f:
        compile(f.read(), path, 'exec')


def test_rotor_monitor_up_rejects_a_bad_config_without_traceback(capsys, tmp_path):
    """A missing rig config or params file: one error line naming it, exit status 2."""
    assert cli_main(['up', '--config', str(tmp_path / 'nope.yaml')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('rotor-monitor up: error: ') and 'nope.yaml' in err
    assert 'Traceback' not in err
    assert cli_main(['up', '--config', RIG, '--params-file', str(tmp_path / 'p.yaml')]) == 2
    assert "--params-file '" in capsys.readouterr().err


@pytest.mark.parametrize('script, argument', [('comparator_node', 'nperseg:=-5'),
                                              ('model_node', 'n_modes:=0')])
def test_node_refuses_a_bad_parameter_with_one_line(dds_env, script, argument):
    """A refused start-up parameter prints its reason and exits 2, no traceback."""
    proc = subprocess.run(
        [sys.executable, '-c', f'import sys; from rotor_monitor.ros.{script} import main; '
         'sys.exit(main())', '--ros-args', '-p', argument],
        cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=CHILD_WAIT_S)
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr and 'out of range' in proc.stderr
