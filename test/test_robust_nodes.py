"""
Live nodes under hostile input (real rclpy in-process, this session's private domain).

comparator_node gets a flood of malformed messages on every input topic
(empty, wrong sizes, NaN/inf, wrong encodings, far-off and backwards
stamps, an infinite mode index, a NaN family) between valid ones: it stays
alive, counts each rejection on /diagnostics, keeps alarming on the valid
messages and takes an empty critical-speed table as a prediction.
model_node tries a broken config version once and keeps its prediction.
Counts and events only, no wall-clock pacing.
"""
import math
import os
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from helpers import sample_prediction
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
import ros_helpers
from ros_helpers import Listener, PREDICTION_TOPICS, spin_until, start_up, warns_at
from rotor_monitor.records import Prediction, SpeedSample, VibrationBlock, WARN
from rotor_monitor.ros import messages
from rotor_monitor.ros.comparator_node import ComparatorNode
from rotor_monitor.ros.model_node import ModelNode
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RIG = os.path.join(ROOT, 'config', 'example_rig.yaml')
S = 1_000_000_000
ros = ros_helpers.ros  # rclpy on this session's private domain (pytest finds it by this name)


def bad_speed_messages(now_ns):
    """Return malformed or unusable JointState messages (each is one rejection)."""
    good = messages.encode_speed(SpeedSample(now_ns, ('engine',), np.array([300.0])))
    far = messages.encode_speed(SpeedSample(now_ns + 10 ** 6 * S, ('engine',), np.array([300.0])))
    nan = messages.encode_speed(SpeedSample(now_ns, ('engine',), np.array([math.nan])))
    return [JointState(), JointState(name=['engine', 'dyno'], velocity=[1.0]),
            JointState(name=['engine'], velocity=[1.0], position=[1.0, 2.0]), far, nan, good]


def bad_vibration_messages(now_ns):
    """Return malformed or unusable VibrationBlock messages (the last one is a duplicate)."""
    block = VibrationBlock(now_ns, 10240.0, ('de_y',), np.ones((256, 1), np.float32))
    out = [messages.topic_class(messages.TOPIC_VIBRATION)()]
    for change in ('no_rate', 'units', 'n_samples', 'samples', 'rate'):
        msg = messages.encode_vibration_typed(block)
        if change == 'no_rate':
            msg.sample_rate_hz = 0.0
        elif change == 'units':
            msg.units = ['furlong/s^2']
        elif change == 'n_samples':
            msg.n_samples = 255
        elif change == 'samples':
            msg.samples = [0.0] * 3
        else:
            msg.sample_rate_hz = math.inf
        out.append(msg)
    far = messages.encode_vibration_typed(VibrationBlock(
        now_ns + 10 ** 6 * S, 10240.0, ('de_y',), np.ones((256, 1), np.float32)))
    return out + [far]


def bad_table_messages(prediction):
    """Return (critical_speeds, campbell) messages a node must refuse."""
    nan_rpm, bad_family = (messages.encode_critical_speeds_typed(prediction) for _ in range(2))
    nan_rpm.critical_speeds[0].rpm = math.nan
    bad_family.critical_speeds[0].family = 200
    short, bad_whirl = (messages.encode_campbell_typed(prediction) for _ in range(2))
    short.modes[0].frequency_hz = [*short.modes[0].frequency_hz, 1.0]  # one too many
    bad_whirl.modes[0].whirl = 9
    return [nan_rpm, bad_family], [short, bad_whirl]


def test_comparator_node_survives_a_flood_on_every_topic(ros):
    """Every bad message is counted on /diagnostics; alarms go on for the valid ones between."""
    node = ComparatorNode(parameter_overrides=[
        Parameter('dwell_time_s', value=0.5), Parameter('stale_timeout_s', value=5.0),
        Parameter('nperseg', value=1024), Parameter('alarm_period_s', value=0.05)])
    ros.add_node(node)
    feeder = rclpy.create_node('hostile_feeder')
    ros.add_node(feeder)
    pub = {topic: feeder.create_publisher(messages.topic_class(topic), topic, qos)
           for topic, qos in ((messages.TOPIC_CRITICAL_SPEEDS, messages.PREDICTION_QOS),
                              (messages.TOPIC_CAMPBELL, messages.PREDICTION_QOS),
                              (messages.TOPIC_SPEED, messages.SPEED_QOS),
                              (messages.TOPIC_VIBRATION, messages.VIBRATION_QOS))}
    got = {'alarms': [], '/diagnostics': []}
    for topic, qos in (('alarms', messages.ALARM_QOS), ('/diagnostics', 10)):
        feeder.create_subscription(DiagnosticArray, topic, got[topic].append, qos)
    counters = node.counters

    def publish(topic, msg):
        before = counters[topic].received
        pub[topic].publish(msg)
        assert spin_until(ros, lambda: counters[topic].received > before)

    # An empty critical-speed table is a prediction (no critical in range), not a failure.
    prediction = sample_prediction(48.0)
    publish(messages.TOPIC_CAMPBELL, messages.encode_campbell_typed(prediction))
    publish(messages.TOPIC_CRITICAL_SPEEDS, messages.encode_critical_speeds_typed(
        Prediction([], prediction.campbell, 'rig')))
    assert node.comparator.prediction is not None
    assert node.comparator.prediction.critical_speeds == []
    # Rows that used to kill the node are refused, the empty prediction stays in use.
    bad_cs, bad_camp = bad_table_messages(prediction)
    for msg in bad_cs:
        publish(messages.TOPIC_CRITICAL_SPEEDS, msg)
    for msg in bad_camp:
        publish(messages.TOPIC_CAMPBELL, msg)
    assert counters[messages.TOPIC_CRITICAL_SPEEDS].malformed == len(bad_cs)
    assert counters[messages.TOPIC_CAMPBELL].malformed == len(bad_camp)
    assert node.comparator.prediction.critical_speeds == []
    # The real prediction after the bad ones is used.
    publish(messages.TOPIC_CRITICAL_SPEEDS, messages.encode_critical_speeds_typed(prediction))
    assert len(node.comparator.prediction.critical_speeds) == 1

    omega = 2900 * 2 * np.pi / 60  # inside the 2880 rpm critical margin
    rng = np.random.default_rng(0)
    start_ns = feeder.get_clock().now().nanoseconds
    n_bad_speed = n_bad_vib = 0
    for k in range(60):
        stamp = start_ns + k * 25_000_000
        if k % 4 == 2:
            for msg in bad_speed_messages(stamp)[:-1]:
                publish(messages.TOPIC_SPEED, msg)
                n_bad_speed += 1
            for msg in bad_vibration_messages(stamp):
                publish(messages.TOPIC_VIBRATION, msg)
                n_bad_vib += 1
        publish(messages.TOPIC_SPEED, messages.encode_speed(
            SpeedSample(stamp + 1, ('engine',), np.array([omega]))))
        publish(messages.TOPIC_VIBRATION, messages.encode_vibration_typed(VibrationBlock(
            stamp, 10240.0, ('de_y',), rng.standard_normal((256, 1)).astype(np.float32))))
        if k % 4 == 2:  # a duplicate of the block just sent: time backwards
            publish(messages.TOPIC_VIBRATION, messages.encode_vibration_typed(VibrationBlock(
                stamp, 10240.0, ('de_y',), np.ones((256, 1), np.float32))))
            n_bad_vib += 1
    speed, vib = counters[messages.TOPIC_SPEED], counters[messages.TOPIC_VIBRATION]
    assert speed.total_rejected == n_bad_speed
    assert vib.total_rejected == n_bad_vib
    assert vib.rejected == {'future_stamp': 15, 'time_backwards': 15}
    assert speed.rejected == {'future_stamp': 15, 'nonfinite': 15}
    assert node.internal_errors == 0 and node.comparator.blocks_processed == 60
    # The dwell alarm of the valid messages was raised in spite of the flood.
    assert spin_until(ros, lambda: any(
        messages.decode_alarms(m)[1][0].level >= WARN for m in got['alarms']))
    assert 'STALE' not in {messages.decode_alarms(got['alarms'][-1])[1][0].message}
    # /diagnostics shows each topic's rejections by kind.
    n_diag = len(got['/diagnostics'])
    assert spin_until(ros, lambda: len(got['/diagnostics']) > n_diag + 1)
    health = {s.source: s for s in messages.decode_alarms(got['/diagnostics'][-1])[1]}
    status = health['/comparator_node: input vibration']
    assert status.level == WARN and status.values['future_stamp'] == '15'
    assert health['/comparator_node: input model/critical_speeds'].values['malformed'] == '2'
    assert health['/comparator_node: comparator'].values['blocks_processed'] == '60'


def test_model_node_tries_a_refused_version_once_and_keeps_its_prediction(ros, tmp_path):
    """A refused update is tried once (not every watch period); `orders: []` is the default."""
    params = tmp_path / 'model.yaml'
    params.write_text('/**:\n  ros__parameters:\n    orders: []\n    n_modes: 3\n'
                      '    n_speeds: 5\n    watch_period_s: 0.0\n')
    rig = tmp_path / 'rig.yaml'
    rig.write_text(open(RIG).read())
    model = ModelNode(cli_args=['--ros-args', '--params-file', str(params)],
                      parameter_overrides=[Parameter('config', value=str(rig))])
    ros.add_node(model)
    good = model.prediction
    assert good is not None and model.rejections == 0  # rcl hands `[]` over as unset
    # A refused parameter value: rejected once, the same file version is not retried.
    assert not model.set_parameters([Parameter('orders', value=['x'])])[0].successful
    for _ in range(10):
        model._watch_config()
    assert model.rejections == 1 and model.prediction is good
    # A YAML alias bomb written over the watched config: one bounded rejection, kept prediction.
    bomb = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + ''.join(
        f'{chr(98 + i)}: &{chr(98 + i)} [' + ','.join([f'*{chr(97 + i)}'] * 9) + ']\n'
        for i in range(8))
    rig.write_text(bomb)
    for _ in range(10):
        model._watch_config()
    assert model.rejections == 2 and model.prediction is good
    status = model._prediction_status()
    assert status.level == WARN and status.values['rejected_updates'] == '2'
    assert 0 < len(status.values['last_rejection']) <= 503


@pytest.mark.parametrize('extra, needle', [
    (['--namespace', '1bad'], 'Invalid namespace'),
    (['--params-file', 'BROKEN'], "Couldn't parse params file"),
    (['--params-file', 'RANGE'], 'alert_mm_s'),
])
def test_rotor_monitor_up_refuses_bad_parameters_with_one_line(dds_env, tmp_path, extra, needle):
    """A bad namespace, params file or value: exit 2, one line, no traceback."""
    files = {'BROKEN': 'a: [\n', 'RANGE': '/**:\n  ros__parameters:\n    alert_mm_s: -4.5\n'}
    args = []
    for arg in extra:
        if arg in files:
            path = tmp_path / f'{arg}.yaml'
            path.write_text(files[arg])
            arg = str(path)
        args.append(arg)
    proc = subprocess.run([sys.executable, '-m', 'rotor_monitor.cli', 'up', '--config', RIG,
                           '--duration', '5', *args], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith('rotor-monitor up')]
    assert len(lines) == 1 and needle in lines[0] and 'Traceback' not in proc.stderr
    assert 'published prediction' not in proc.stderr  # refused before the model was computed


@pytest.mark.slow
def test_rotor_monitor_up_outlives_bad_prediction_rows(ros, tmp_path):
    """One model/* row with a NaN speed or a too short mode no longer ends `rotor-monitor up`."""
    proc = start_up(tmp_path, '/cell5', 90)
    try:
        late = Listener(ros, 'cell5_screen', {
            **PREDICTION_TOPICS, messages.TOPIC_ALARMS: (DiagnosticArray, messages.ALARM_QOS)},
            namespace='/cell5')
        assert spin_until(ros, lambda: late.got['model/critical_speeds'] and late.got['alarms'],
                          timeout_s=60.0), 'no latched prediction/alarms from the child process'
        pubs = {t: late.node.create_publisher(messages.topic_class(t), t, messages.PREDICTION_QOS)
                for t in (messages.TOPIC_CRITICAL_SPEEDS, messages.TOPIC_CAMPBELL)}
        assert spin_until(ros, lambda: all(late.node.count_subscribers(t) >= 2 for t in pubs))
        prediction = messages.decode_prediction(late.got['model/critical_speeds'][-1],
                                                late.got['model/campbell'][-1])
        bad_cs, bad_camp = bad_table_messages(prediction)
        pubs[messages.TOPIC_CRITICAL_SPEEDS].publish(bad_cs[0])
        pubs[messages.TOPIC_CAMPBELL].publish(bad_camp[0])
        # Still alive and still alarming at a predicted critical speed.
        critical = prediction.critical_speeds[0]
        assert warns_at(ros, late, critical, timeout_s=30.0)
        assert proc.poll() is None, 'rotor-monitor up ended'
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert 'Traceback' not in out and 'critical_speeds[0].rpm=nan' in out, out
