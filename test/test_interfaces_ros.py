"""
The typed topics and per-cell diagnostics over real DDS (this session's private domain).

Two test cells (/cell_a, /cell_b) run model_node + comparator_node side by
side: the ROS graph shows the rotor_monitor_msgs types, the /diagnostics
status names never collide, hardware_id is the short rig id and the
comparator's prediction inputs count. A subscriber in another process gets
the latched CriticalSpeedArray. A BEST_EFFORT driver against a RELIABLE
subscription is counted on /diagnostics with the side to change.
"""
import os
import subprocess
import sys
import textwrap

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
import ros_helpers
from ros_helpers import SMALL_MODEL as SMALL
from ros_helpers import spin_until
from rotor_monitor.records import SpeedSample, WARN
from rotor_monitor.ros import messages
from rotor_monitor.ros.comparator_node import ComparatorNode
from rotor_monitor.ros.model_node import ModelNode

pytestmark = pytest.mark.ros
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ros = ros_helpers.ros  # rclpy on this session's private domain (pytest finds it by this name)
CELLS = ('/cell_a', '/cell_b')


def test_two_namespaced_cells_show_typed_topics_and_distinct_diagnostics(ros):
    """Typed topics in the graph; every status name is '<node FQN>: <task>', unique per cell."""
    nodes = {}
    for cell in CELLS:
        rig_id = f'rig{cell[-1]}'
        nodes[cell] = (
            ModelNode(namespace=cell, parameter_overrides=[
                *SMALL, Parameter('rig_id', value=rig_id)]),
            ComparatorNode(namespace=cell, parameter_overrides=[
                Parameter('rig_id', value=rig_id)]))
        for node in nodes[cell]:
            ros.add_node(node)
    screen = rclpy.create_node('runtime_monitor')
    ros.add_node(screen)
    seen = {}  # status name -> (hardware_id, level)
    screen.create_subscription(DiagnosticArray, messages.TOPIC_DIAGNOSTICS, lambda m: seen.update(
        {s.name: (s.hardware_id, s.level) for s in m.status}), 10)
    comparators = [pair[1] for pair in nodes.values()]
    assert spin_until(ros, lambda: all(c.comparator.prediction is not None for c in comparators),
                      timeout_s=30.0)
    expected = {f'{cell}/{node}: {task}' for cell in CELLS for node, task in (
        ('model_node', 'prediction'), ('model_node', 'input speed'), ('model_node', 'qos'),
        ('comparator_node', 'input vibration'), ('comparator_node', 'input speed'),
        ('comparator_node', 'input model/critical_speeds'),
        ('comparator_node', 'input model/campbell'), ('comparator_node', 'comparator'),
        ('comparator_node', 'qos'))}
    assert spin_until(ros, lambda: expected <= set(seen), timeout_s=10.0), expected - set(seen)
    ours = {name: value for name, value in seen.items() if name.startswith(CELLS)}
    assert set(ours) == expected  # 18 rows: no name shared by the two cells
    assert {name: hw for name, (hw, _) in ours.items()} == {
        name: f'rig{name[6]}' for name in expected}
    for comparator in comparators:  # the latched prediction was counted on arrival
        assert comparator.counters[messages.TOPIC_CRITICAL_SPEEDS].received >= 1
        assert comparator.counters[messages.TOPIC_CAMPBELL].received >= 1
    # The graph lists the typed messages; their fields are there to pick.
    graph = dict(screen.get_topic_names_and_types())
    for cell in CELLS:
        for topic in (messages.TOPIC_CRITICAL_SPEEDS, messages.TOPIC_CAMPBELL,
                      messages.TOPIC_VIBRATION, messages.TOPIC_MODES):
            assert graph[f'{cell}/{topic}'] == [messages.TOPIC_TYPES[topic]], topic
    late = {}
    screen.create_subscription(
        messages.topic_class(messages.TOPIC_CRITICAL_SPEEDS), '/cell_b/model/critical_speeds',
        lambda m: late.setdefault('msg', m), messages.PREDICTION_QOS)
    assert spin_until(ros, lambda: 'msg' in late)
    msg = late['msg']
    model_b = nodes['/cell_b'][0]
    assert msg.rig == model_b.prediction.rig and len(msg.config_sha256) == 64
    assert [c.rpm for c in msg.critical_speeds] == [
        c.rpm for c in model_b.prediction.critical_speeds]
    assert all(c.stable == (c.damping_ratio >= 0) for c in msg.critical_speeds)
    assert list(msg.orders) == model_b.prediction.campbell.orders


CHILD = textwrap.dedent("""
    import sys, time
    import rclpy
    from rotor_monitor.ros import messages
    rclpy.init()
    node = rclpy.create_node('other_process_screen', namespace='/cell_x')
    got = []
    node.create_subscription(messages.topic_class(messages.TOPIC_CRITICAL_SPEEDS),
                             messages.TOPIC_CRITICAL_SPEEDS, got.append, messages.PREDICTION_QOS)
    end = time.monotonic() + 30
    while not got and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    if got:
        msg = got[0]
        print(type(msg).__module__, type(msg).__name__, len(msg.critical_speeds), msg.rig,
              msg.critical_speeds[0].rpm, sep='|')
    sys.exit(0 if got else 1)
""")


def test_a_subscriber_in_another_process_gets_the_latched_critical_speeds(ros):
    """The prediction was published before the other process existed: it still arrives."""
    model = ModelNode(namespace='/cell_x', parameter_overrides=SMALL)
    ros.add_node(model)
    assert model.prediction is not None  # published (latched) in the constructor
    child = subprocess.Popen([sys.executable, '-c', CHILD], cwd=ROOT, env=dict(os.environ),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while child.poll() is None:
            ros.spin_once(timeout_sec=0.05)
        out, err = child.communicate(timeout=5)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, err
    module, name, count, rig, rpm = out.strip().splitlines()[-1].split('|')
    assert (module.split('.')[0], name) == ('rotor_monitor_msgs', 'CriticalSpeedArray')
    assert int(count) == len(model.prediction.critical_speeds) and rig == model.prediction.rig
    assert float(rpm) == pytest.approx(model.prediction.critical_speeds[0].rpm)


def test_a_best_effort_driver_is_counted_with_the_side_to_change(ros):
    """A sensor-data (BEST_EFFORT) speed publisher never matches: /diagnostics says so."""
    model = ModelNode(namespace='/cell_q', parameter_overrides=SMALL)
    ros.add_node(model)
    driver = rclpy.create_node('can_driver', namespace='/cell_q')
    ros.add_node(driver)
    assert model.qos_events.status().message == 'no QoS events'
    pub = driver.create_publisher(messages.topic_class(messages.TOPIC_SPEED),
                                  messages.TOPIC_SPEED, QoSProfile(
                                      depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    assert spin_until(ros, lambda: model.qos_events.total() > 0, timeout_s=10.0)
    status = model.qos_events.status()
    assert status.level == WARN
    assert int(status.values['subscription speed incompatible_qos']) >= 1
    assert ('/cell_q/speed: publisher /cell_q/can_driver offers BEST_EFFORT, /cell_q/model_node '
            'subscribes RELIABLE; set the driver to RELIABLE') in status.message
    # The speed never reaches the model: nothing is received, only the event is counted.
    pub.publish(messages.encode_speed(SpeedSample(5, ('xhd',), np.array([150.0]))))
    for _ in range(20):
        ros.spin_once(timeout_sec=0.02)
    assert model.speed_counter.received == 0
    # The comparator reports the same driver on speed and on vibration, each once.
    comparator = ComparatorNode(namespace='/cell_q')
    ros.add_node(comparator)
    driver.create_publisher(messages.topic_class(messages.TOPIC_VIBRATION),
                            messages.TOPIC_VIBRATION, QoSProfile(
                                depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    assert spin_until(ros, lambda: len(comparator.qos_events.status().values) == 2)
    status = comparator.qos_events.status()
    assert set(status.values) == {'subscription speed incompatible_qos',
                                  'subscription vibration incompatible_qos'}
    for topic in ('speed', 'vibration'):
        assert (f'/cell_q/{topic}: publisher /cell_q/can_driver offers BEST_EFFORT, '
                '/cell_q/comparator_node subscribes RELIABLE') in status.message
