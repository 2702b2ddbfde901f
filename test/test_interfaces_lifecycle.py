"""
The managed (lifecycle) ingest_node: configure / activate / deactivate / cleanup.

Configure loads the DBC and checks the channel map (a refusal names the
message and leaves the node unconfigured); activate opens the bus and reads;
deactivate closes it (frames sent then are not read); a second activate
reads again. A python-can virtual bus of this test's own channel.
"""
import time

import can
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
import ros_helpers
from rotor_monitor.records import ERROR, STALE
from rotor_monitor.ros.ingest_node import IngestNode

pytestmark = pytest.mark.ros
ros = ros_helpers.ros  # rclpy on this session's private domain (pytest finds it by this name)
OK_ = TransitionCallbackReturn.SUCCESS


def frames_read_after(node, bus, n=5, timeout_s=5.0):
    """Send ``n`` frames on ``bus``; return how many more frames ``node`` read."""
    before = node.pump.counters.frames
    for k in range(n):
        bus.send(can.Message(arbitration_id=0x7E0, data=bytes([k] * 8), is_extended_id=False))
    end = time.monotonic() + timeout_s
    while node.pump.counters.frames < before + n and time.monotonic() < end:
        time.sleep(0.02)
    time.sleep(0.2)  # frames that would still arrive late
    return node.pump.counters.frames - before


def test_transitions_open_and_close_the_bus(ros):
    """Unconfigured -> inactive -> active reads; inactive reads nothing; active again reads."""
    channel = 'lifecycle_test_bus'
    node = IngestNode(namespace='/cell_l', parameter_overrides=[
        Parameter('autostart', value=False), Parameter('interface', value='virtual'),
        Parameter('channel', value=channel), Parameter('rig_id', value='smearf_4hp')])
    ros.add_node(node)
    bus = can.Bus(interface='virtual', channel=channel, receive_own_messages=False)
    try:
        assert node.lifecycle == 'unconfigured' and node.pump is None
        assert node.health().level == STALE and 'unconfigured' in node.health().message
        assert node.trigger_configure() == OK_ and node.lifecycle == 'inactive'
        assert node.trigger_activate() == OK_ and node.lifecycle == 'active'
        end = time.monotonic() + 5.0
        while node.pump.state != 'running' and time.monotonic() < end:
            time.sleep(0.02)
        assert frames_read_after(node, bus) == 5
        assert node.health().values['lifecycle'] == 'active'
        assert node.trigger_deactivate() == OK_ and node.lifecycle == 'inactive'
        stopped = node.pump
        for k in range(5):
            bus.send(can.Message(arbitration_id=0x7E0, data=bytes(8), is_extended_id=False))
        time.sleep(0.3)
        assert stopped.counters.frames == 5  # closed: nothing more was read
        assert node.trigger_activate() == OK_ and node.pump is not stopped
        end = time.monotonic() + 5.0
        while node.pump.state != 'running' and time.monotonic() < end:
            time.sleep(0.02)
        assert frames_read_after(node, bus) == 5
        assert node.trigger_deactivate() == OK_ and node.trigger_cleanup() == OK_
        assert node.lifecycle == 'unconfigured' and node.pump is None
    finally:
        bus.shutdown()


def test_a_refused_configuration_names_the_message_and_stays_unconfigured(ros):
    """Configure fails on an unknown DBC message; /diagnostics shows why; no bus is opened."""
    node = IngestNode(namespace='/cell_l', parameter_overrides=[
        Parameter('vibration_channels', value=['de_y=NO_SUCH_MESSAGE'])])  # autostart
    ros.add_node(node)
    assert node.lifecycle == 'unconfigured' and node.pump is None
    status = node.health()
    assert status.level == ERROR and "no message 'NO_SUCH_MESSAGE' in the DBC" in status.message
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
