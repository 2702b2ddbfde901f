"""Round trips of the topic contract through rclpy and rosbags (CDR) messages."""
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, Stores
from rotor_model.results import CampbellResult, CriticalSpeed, TrackedMode
from rotor_monitor.records import (
    AlarmStatus,
    ERROR,
    ModesAtSpeed,
    OverallLevel,
    Prediction,
    SpeedSample,
    VibrationBlock,
    WARN,
)
from rotor_monitor.ros import messages as m
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64MultiArray

TYPESTORE = get_typestore(Stores.ROS2_KILTED)


def via_rosbags(msg, msgtype):
    """
    Serialise an rclpy message to CDR and read it back with rosbags, as a bag replay does.

    rclpy's serialize_message (Fast-CDR) can return a buffer with up to 12
    trailing bytes after the payload (cf. eProsima/Fast-CDR#299), which
    rosbags' size check rejects; they are cut off in 4-byte steps.
    """
    raw = serialize_message(msg)
    for cut in range(0, 17, 4):
        try:
            return TYPESTORE.deserialize_cdr(raw[:len(raw) - cut], msgtype)
        except SerdeError:
            continue
    raise AssertionError(f'rosbags cannot read the {msgtype} CDR of {len(raw)} bytes')


def sample_prediction():
    """Return a two-mode prediction with one critical speed per mode."""
    speeds = np.linspace(0.0, 3000.0, 7)
    modes = [TrackedMode(0, 'lateral', 'backward', 20.0 - speeds / 1000, np.full(7, 0.02)),
             TrackedMode(1, 'torsional', 'none', np.full(7, 45.5), np.full(7, 0.05))]
    cs = [CriticalSpeed(1171.875, 1.0, 0, 18.83, 'lateral', 'backward', 0.02, 25.0, 16.0, 33.0),
          CriticalSpeed(2730.0, 1.0, 1, 45.5, 'torsional', 'none', 0.05, 10.0, 5.0, 9.0)]
    camp = CampbellResult(speeds, modes, [1.0, 2.0, 0.5], cs, (1500.0, 2500.0))
    return Prediction(cs, camp, rig='xhd')


@pytest.mark.parametrize('through_bag', [False, True])
def test_vibration_round_trip(through_bag):
    """Samples, channel names, stamp, frame and rate survive; the buffer is not copied per item."""
    rng = np.random.default_rng(1)
    samples = rng.standard_normal((2048, 3)).astype(np.float32)
    block = VibrationBlock(1_700_000_000_123_456_789, 25600.0, ('de_y', 'de_z', 'nde_y'),
                           samples, 'rig')
    msg = m.encode_vibration(block)
    assert msg.point_step == 12 and msg.width == 2048 and msg.row_step == 12 * 2048
    if through_bag:
        msg = via_rosbags(msg, 'sensor_msgs/msg/PointCloud2')
        assert isinstance(msg.data, np.ndarray)
    back = m.decode_vibration(msg)
    assert back.stamp_ns == block.stamp_ns
    assert back.sample_rate_hz == 25600.0 and back.frame_id == 'rig'
    assert back.channels == block.channels
    assert back.samples.dtype == np.float32 and back.samples.shape == (2048, 3)
    np.testing.assert_array_equal(back.samples, samples)
    assert np.shares_memory(back.samples, np.frombuffer(msg.data, np.uint8))


def test_vibration_malformed_names_topic_and_field():
    """Malformed blocks raise MessageFormatError naming the topic and the field."""
    block = VibrationBlock(0, 1000.0, ('a', 'b'), np.zeros((10, 2), np.float32))
    msg = m.encode_vibration(block)
    msg.header.frame_id = 'rig'
    with pytest.raises(m.MessageFormatError, match=r'cell3/vibration: header.frame_id'):
        m.decode_vibration(msg, topic='cell3/vibration')
    msg = m.encode_vibration(block)
    msg.point_step = 4
    with pytest.raises(m.MessageFormatError, match='point_step=4'):
        m.decode_vibration(msg)
    msg = m.encode_vibration(block)
    msg.width = 11
    with pytest.raises(m.MessageFormatError, match='data has 80 bytes'):
        m.decode_vibration(msg)
    msg = m.encode_vibration(block)
    msg.fields[1].datatype = 8
    with pytest.raises(m.MessageFormatError, match=r"fields\[1\] \('b'\) datatype=8"):
        m.decode_vibration(msg)
    with pytest.raises(m.MessageFormatError, match='does not match 3 channels'):
        m.encode_vibration(VibrationBlock(0, 1.0, ('a', 'b', 'c'), np.zeros((4, 2))))
    assert isinstance(PointCloud2(), type(msg))


@pytest.mark.parametrize('through_bag', [False, True])
def test_speed_round_trip(through_bag):
    """Velocity in rad/s and optional shaft angle survive; empty position reads as None."""
    sample = SpeedSample(5_000_000_001, ('engine', 'dyno'), np.array([150.0, 75.5]),
                         np.array([1.25, np.nan]))
    plain = SpeedSample(7, ('engine',), np.array([10.0]))
    msgs = [m.encode_speed(sample), m.encode_speed(plain)]
    if through_bag:
        msgs = [via_rosbags(x, 'sensor_msgs/msg/JointState') for x in msgs]
    back, back_plain = (m.decode_speed(x) for x in msgs)
    assert back.stamp_ns == 5_000_000_001 and back.names == ('engine', 'dyno')
    np.testing.assert_array_equal(back.velocity_rad_s, [150.0, 75.5])
    np.testing.assert_array_equal(back.position_rad, [1.25, np.nan])
    assert back_plain.position_rad is None
    bad = JointState(name=['a', 'b'], velocity=[1.0])
    with pytest.raises(m.MessageFormatError, match='velocity has 1 entries for 2 names'):
        m.decode_speed(bad)


@pytest.mark.parametrize('through_bag', [False, True])
def test_prediction_round_trip(through_bag):
    """Critical speeds and Campbell tables rebuild the same Prediction, codes mapped back."""
    pred = sample_prediction()
    cs_msg, camp_msg = m.encode_prediction(pred)
    assert cs_msg.layout.dim[0].size == 2 and cs_msg.layout.dim[1].size == 10
    assert camp_msg.layout.dim[0].size == 14
    if through_bag:
        cs_msg = via_rosbags(cs_msg, 'std_msgs/msg/Float64MultiArray')
        camp_msg = via_rosbags(camp_msg, 'std_msgs/msg/Float64MultiArray')
    back = m.decode_prediction(cs_msg, camp_msg)
    assert back.rig == 'xhd'
    assert [c.as_dict() for c in back.critical_speeds] == [
        c.as_dict() for c in pred.critical_speeds]
    camp = back.campbell
    np.testing.assert_array_equal(camp.speeds_rpm, pred.campbell.speeds_rpm)
    assert camp.orders == [1.0, 2.0, 0.5] and camp.operating_range_rpm == (1500.0, 2500.0)
    assert [(t.index, t.family, t.whirl) for t in camp.modes] == [
        (0, 'lateral', 'backward'), (1, 'torsional', 'none')]
    np.testing.assert_array_equal(camp.modes[0].frequency_hz, pred.campbell.modes[0].frequency_hz)
    np.testing.assert_allclose(camp.frequencies_at(1500.0), [18.5, 45.5])


def test_modes_round_trip_and_bad_codes():
    """model/modes round trip; a family code out of range names topic and field."""
    modes = ModesAtSpeed(1234.5, np.array([0, 3]), np.array([18.0, 60.0]),
                         np.array([0.02, 0.01]), ('lateral', 'body'), ('forward', 'none'))
    back = m.decode_modes(via_rosbags(m.encode_modes(modes), 'std_msgs/msg/Float64MultiArray'))
    assert back.speed_rpm == 1234.5 and back.family == ('lateral', 'body')
    np.testing.assert_array_equal(back.mode_index, [0, 3])
    msg = m.encode_modes(modes)
    msg.data[2] = 17.0
    with pytest.raises(m.MessageFormatError, match='model/modes: family code 17.0'):
        m.decode_modes(msg)
    with pytest.raises(m.MessageFormatError, match="row kind 'mode', expected 'critical_speed'"):
        m.decode_critical_speeds(msg)
    with pytest.raises(m.MessageFormatError, match='layout.dim has 0 entries'):
        m.decode_campbell(Float64MultiArray())


@pytest.mark.parametrize('through_bag', [False, True])
def test_alarms_and_overall_round_trip(through_bag):
    """Alarm levels (bytes in rclpy, int in rosbags) and overall numbers survive."""
    statuses = [AlarmStatus('critical_speed', WARN, 'inside margin', {'speed_rpm': '1200.0'}),
                AlarmStatus('sensor_health/de_y', ERROR, 'NaN samples', {})]
    overall = [OverallLevel('de_y', 42, 2.5, 0.9, 1.1, -30.0, 1500.0, WARN)]
    alarm_msg = m.encode_alarms(statuses, 42, 'xhd')
    overall_msg = m.encode_overall(overall, 42, 'xhd')
    assert isinstance(alarm_msg, DiagnosticArray) and alarm_msg.status[0].level == b'\x01'
    if through_bag:
        alarm_msg = via_rosbags(alarm_msg, 'diagnostic_msgs/msg/DiagnosticArray')
        overall_msg = via_rosbags(overall_msg, 'diagnostic_msgs/msg/DiagnosticArray')
    stamp, back = m.decode_alarms(alarm_msg)
    assert stamp == 42 and back == statuses
    assert m.decode_overall(overall_msg) == overall
