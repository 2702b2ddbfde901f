"""``rotor-monitor up`` prints every alarm level change by default (``--quiet`` turns it off)."""
import os
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import write_params
from rotor_monitor.records import SpeedSample, WARN
from rotor_monitor.ros import messages
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RIG = os.path.join(ROOT, 'config', 'example_rig.yaml')


@pytest.mark.parametrize('quiet', [False, True])
def test_up_prints_alarm_level_changes(dds_env, tmp_path, quiet):
    """Running at a predicted critical: one 'WARN critical_speed at N rpm' line (none quiet)."""
    namespace = f'/cell_up{int(quiet)}'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rotor_monitor.cli', 'up', '--config', RIG, '--namespace',
         namespace, '--duration', '60', '--params-file', str(write_params(tmp_path)),
         *(['--quiet'] if quiet else [])],
        cwd=ROOT, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    rclpy.init()
    executor = SingleThreadedExecutor()
    node = rclpy.create_node('up_test_tach', namespace=namespace)
    executor.add_node(node)
    got = {'critical': [], 'alarms': []}
    node.create_subscription(messages.topic_class(messages.TOPIC_CRITICAL_SPEEDS),
                             messages.TOPIC_CRITICAL_SPEEDS,
                             got['critical'].append, messages.PREDICTION_QOS)
    node.create_subscription(DiagnosticArray, messages.TOPIC_ALARMS, got['alarms'].append,
                             messages.ALARM_QOS)
    pub = node.create_publisher(JointState, messages.TOPIC_SPEED, messages.SPEED_QOS)
    try:
        end = time.monotonic() + 50.0
        while not got['critical'] and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        assert got['critical'], 'no prediction from rotor-monitor up'
        rpm = messages.decode_critical_speeds(got['critical'][-1])[0].rpm
        warned = False
        while not warned and time.monotonic() < end:
            pub.publish(messages.encode_speed(SpeedSample(
                node.get_clock().now().nanoseconds, ('xhd',),
                np.array([rpm * 2 * np.pi / 60]))))
            executor.spin_once(timeout_sec=0.05)
            warned = any(s.level == WARN
                         for m in got['alarms'][-1:] for s in messages.decode_alarms(m)[1]
                         if s.source == 'critical_speed')
        assert warned, 'the comparator never warned at the critical speed'
        executor.spin_once(timeout_sec=1.0)
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
        node.destroy_node()
        rclpy.try_shutdown()
    lines = [line for line in out.splitlines() if 'critical_speed at' in line]
    if quiet:
        assert not lines, out
    else:
        assert any(line.startswith('[') and '] WARN  critical_speed at ' in line and
                   f'of critical speed {rpm:.0f} rpm' in line for line in lines), out
    assert 'Traceback' not in out, out
