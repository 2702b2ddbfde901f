"""
Helpers of the tests that run nodes over DDS: rclpy start-up, spinning, listeners, child `up`.

Kept apart from ``helpers.py`` because these import rclpy and the message packages: the
offline tests import ``helpers`` and must run without the ``ros`` extra. A test module uses
the fixture by binding it to its own name (pytest finds fixtures by module attribute)::

    import ros_helpers
    ros = ros_helpers.ros
"""
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rotor_monitor.records import SpeedSample, WARN
from rotor_monitor.ros import messages
from rotor_monitor.shipped import config_path
from sensor_msgs.msg import JointState

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RIG = config_path('example_rig.yaml')
# Model node parameters of a quick prediction of the example rig (4 modes, 9 speeds).
SMALL_MODEL = [Parameter('config', value=RIG), Parameter('n_modes', value=4),
               Parameter('n_speeds', value=9), Parameter('watch_period_s', value=0.2)]
PREDICTION_TOPICS = {
    topic: (messages.topic_class(topic), messages.PREDICTION_QOS) for topic in (
        messages.TOPIC_CRITICAL_SPEEDS, messages.TOPIC_CAMPBELL, messages.TOPIC_MODES)
}


@pytest.fixture
def ros(dds_env):
    """Initialise rclpy on this session's private domain; yield an executor."""
    rclpy.init()
    executor = SingleThreadedExecutor()
    yield executor
    executor.shutdown()
    for node in list(executor.get_nodes()):
        node.destroy_node()
    rclpy.try_shutdown()


def spin_until(executor, predicate, timeout_s=60.0):
    """
    Spin until ``predicate()`` is true; return it (False after the timeout).

    The default timeout is a safety net, generous for a loaded machine: the wait ends as
    soon as the predicate holds.
    """
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return bool(predicate())


class Listener:
    """A node that records every message of some topics (latched QoS where given)."""

    def __init__(self, executor, name, topics, namespace=''):
        """Subscribe ``topics`` {name: (type, qos)}; messages go to self.got[name]."""
        self.node = rclpy.create_node(name, namespace=namespace)
        self.got = {t: [] for t in topics}
        for topic, (msg_type, qos) in topics.items():
            self.node.create_subscription(msg_type, topic, self.got[topic].append, qos)
        executor.add_node(self.node)


def warns_at(ros, late, critical, timeout_s):
    """Hold the speed at ``critical`` through ``late``'s node; True once the alarm names it."""
    pub = late.node.create_publisher(JointState, 'speed', messages.SPEED_QOS)
    assert spin_until(ros, lambda: late.node.count_subscribers('speed') >= 2)

    def warned():
        now = late.node.get_clock().now().nanoseconds
        pub.publish(messages.encode_speed(SpeedSample(
            now, ('xhd',), np.array([critical.rpm * 2 * np.pi / 60]))))
        status = messages.decode_alarms(late.got['alarms'][-1])[1][0]
        return status.level == WARN and f'{critical.rpm:.0f} rpm' in status.message

    return spin_until(ros, warned, timeout_s=timeout_s)


def write_params(tmp_path):
    """Write a small parameters file (both nodes) and return its path."""
    path = tmp_path / 'params.yaml'
    path.write_text('/**/model_node:\n  ros__parameters:\n    n_modes: 4\n    n_speeds: 9\n'
                    '/**/comparator_node:\n  ros__parameters:\n    alarm_period_s: 0.2\n')
    return path


# The least lifetime (s) of a child `up`: its --duration only keeps a child from outliving a
# test that died (every test terminates its child); a loaded machine may take minutes.
CHILD_MIN_LIFETIME_S = 600


def start_up(tmp_path, namespace, duration_s, *extra):
    """
    Start `rotor-monitor up` on the example rig in a child process under ``namespace``.

    It runs ``duration_s`` but at least CHILD_MIN_LIFETIME_S, so it never ends under a test
    that is slow because the machine is loaded; the test terminates it.
    """
    lifetime = max(duration_s, CHILD_MIN_LIFETIME_S)
    return subprocess.Popen(
        [sys.executable, '-m', 'rotor_monitor.cli', 'up', '--config', RIG, '--namespace',
         namespace, '--duration', str(lifetime), '--params-file', str(write_params(tmp_path)),
         *extra], cwd=ROOT, env=dict(os.environ), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
