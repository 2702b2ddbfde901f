"""
The typed rotor_monitor_msgs contract without DDS: codecs, constants, bags old and new.

Round trips through rclpy and rosbags (CDR) messages; the FAMILY_* / WHIRL_*
constants of the .msg files are rotor_model's code lists; a bag written by
the project holds the typed VibrationBlock with its definition and replays,
and so does a bag of the legacy PointCloud2 blocks.
"""
import math

from helpers import sample_prediction
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from rotor_model.results import FAMILIES, InstabilityOnset, WHIRLS
from rotor_monitor.ingest.sources import BagSource, JOINT_STATE, POINT_CLOUD
from rotor_monitor.records import ModesAtSpeed, SpeedSample, VibrationBlock
from rotor_monitor.ros import messages
from rotor_monitor.ros.bag_writer import BagRecorder, to_rosbags

TYPESTORE = messages.register_msgs(get_typestore(Stores.ROS2_KILTED))


def via_rosbags(msg, msgtype):
    """Serialise an rclpy message (rclpy's CDR) and read it back with rosbags."""
    raw = serialize_message(msg)
    for cut in range(0, 17, 4):  # rclpy may pad up to 12 bytes (see test_messages.via_rosbags)
        try:
            return TYPESTORE.deserialize_cdr(raw[:len(raw) - cut], msgtype)
        except Exception:  # noqa: B902 - try the next cut
            continue
    raise AssertionError(f'rosbags cannot read the {msgtype} CDR of {len(raw)} bytes')


def onset_prediction():
    """Return the two-mode sample prediction with one instability onset and a config hash."""
    prediction = sample_prediction(48.0)
    prediction.campbell.instability_onsets = [InstabilityOnset(
        2400.0, 0, 'lateral', 'forward', 41.0, -0.012, 2800.0, 'cross-coupled bearings')]
    prediction.config_sha256 = 'c0ffee' * 10 + 'abcd'
    return prediction


def test_family_and_whirl_constants_are_rotor_models_code_lists():
    """CriticalSpeed.FAMILY_* / WHIRL_* equal the indices into FAMILIES / WHIRLS."""
    cls = messages.topic_class(messages.TOPIC_CRITICAL_SPEEDS)
    element = messages.msg_class('rotor_monitor_msgs/msg/CriticalSpeed')
    assert cls.__name__ == 'CriticalSpeedArray'
    assert [getattr(element, f'FAMILY_{f.upper()}') for f in FAMILIES] == \
        list(range(len(FAMILIES)))
    assert [getattr(element, f'WHIRL_{w.upper()}') for w in WHIRLS] == list(range(len(WHIRLS)))
    assert {messages.TOPIC_TYPES[t] for t in messages.LEGACY_TYPES} <= set(
        messages.msg_definitions())


@pytest.mark.parametrize('through_bag', [False, True])
def test_typed_prediction_round_trip_keeps_onsets_hash_and_stability(through_bag):
    """Every field survives; ``stable`` follows the damping sign; onsets come back whole."""
    prediction = onset_prediction()
    prediction.critical_speeds[0].damping_ratio = -0.01
    cs_msg, camp_msg = messages.encode_prediction_typed(prediction, 1_700_000_000_000_000_007)
    assert [c.stable for c in cs_msg.critical_speeds] == [False] + [True] * (
        len(prediction.critical_speeds) - 1)
    assert cs_msg.critical_speeds[0].family == FAMILIES.index(
        prediction.critical_speeds[0].family)
    assert cs_msg.instability_onsets[0].mechanism == 'cross-coupled bearings'
    if through_bag:
        cs_msg = via_rosbags(cs_msg, messages.TOPIC_TYPES[messages.TOPIC_CRITICAL_SPEEDS])
        camp_msg = via_rosbags(camp_msg, messages.TOPIC_TYPES[messages.TOPIC_CAMPBELL])
    assert messages.stamp_to_ns(cs_msg.header.stamp) == 1_700_000_000_000_000_007
    back = messages.decode_prediction(cs_msg, camp_msg)
    assert back.critical_speeds == prediction.critical_speeds
    assert back.rig == prediction.rig and back.config_sha256 == prediction.config_sha256
    assert back.campbell.instability_onsets == prediction.campbell.instability_onsets
    assert back.campbell.orders == prediction.campbell.orders
    assert back.campbell.operating_range_rpm == prediction.campbell.operating_range_rpm
    np.testing.assert_array_equal(back.campbell.speeds_rpm, prediction.campbell.speeds_rpm)
    for got, want in zip(back.campbell.modes, prediction.campbell.modes, strict=True):
        assert (got.index, got.family, got.whirl) == (want.index, want.family, want.whirl)
        np.testing.assert_array_equal(got.frequency_hz, want.frequency_hz)


@pytest.mark.parametrize('through_bag', [False, True])
def test_typed_vibration_block_round_trip_and_units(through_bag):
    """Row-major float32 samples, rate, frame, units, sequence; 'g' is converted to m/s^2."""
    rng = np.random.default_rng(3)
    samples = rng.standard_normal((512, 3)).astype(np.float32)
    block = VibrationBlock(1_700_000_000_123_456_789, 25600.0, ('de_y', 'de_z', 'nde_y'),
                           samples, 'rig')
    msg = messages.encode_vibration_typed(block, sequence=41)
    assert msg.n_samples == 512 and list(msg.units) == ['m/s^2'] * 3 and msg.sequence == 41
    assert list(msg.samples[:3]) == samples[0].tolist()  # row-major: sample 0 of each channel
    if through_bag:
        msg = via_rosbags(msg, messages.TOPIC_TYPES[messages.TOPIC_VIBRATION])
    back = messages.decode_vibration(msg)
    assert (back.stamp_ns, back.sample_rate_hz, back.frame_id, back.channels) == (
        block.stamp_ns, 25600.0, 'rig', block.channels)
    np.testing.assert_array_equal(back.samples, samples)
    in_g = messages.encode_vibration_typed(block)
    in_g.units = ['g', 'm/s^2', 'g']
    np.testing.assert_allclose(messages.decode_vibration(in_g).samples[:, 0],
                               samples[:, 0] * 9.80665, rtol=1e-6)


def test_typed_modes_round_trip():
    """ModeArray: speed, indices, families, whirls, frequencies, damping."""
    modes = ModesAtSpeed(1450.0, np.array([0, 3]), np.array([12.5, 80.25]),
                         np.array([0.01, 0.2]), ('lateral', 'torsional'), ('forward', 'none'))
    back = messages.decode_modes(messages.encode_modes_typed(modes, 5))
    assert back.speed_rpm == 1450.0 and back.family == modes.family and back.whirl == modes.whirl
    np.testing.assert_array_equal(back.mode_index, modes.mode_index)
    np.testing.assert_array_equal(back.frequency_hz, modes.frequency_hz)


def bad_vibration():
    """Return (typed message, expected error text) pairs that break the contract."""
    block = VibrationBlock(0, 1000.0, ('a', 'b'), np.ones((4, 2), np.float32))
    out = []
    for field, value, text in (
            ('sample_rate_hz', math.nan, 'sample_rate_hz=nan'),
            ('channels', ['a', 'a'], 'repeat a channel'),
            ('channels', [], 'channels is empty'),
            ('units', ['m/s^2'], 'units has 1 entries for 2 channels'),
            ('units', ['m/s^2', 'furlong'], "units[1] ('b') 'furlong', allowed"),
            ('n_samples', 0, 'n_samples=0'),
            ('n_samples', 5, 'samples has 8 values')):
        msg = messages.encode_vibration_typed(block)
        setattr(msg, field, value)
        out.append((msg, text))
    return out


@pytest.mark.parametrize('msg, text', bad_vibration())
def test_a_typed_block_that_breaks_the_contract_is_one_error_naming_the_field(msg, text):
    """Each broken field: one MessageFormatError naming the topic and the field."""
    with pytest.raises(messages.MessageFormatError, match=r'^/cell3/vibration: ') as err:
        messages.decode_vibration(msg, '/cell3/vibration')
    assert text in str(err.value)


def test_a_typed_prediction_that_breaks_the_contract_names_the_field():
    """Infinite critical speed, unknown family code, a mode with the wrong number of speeds."""
    cs_msg, camp_msg = messages.encode_prediction_typed(onset_prediction())
    cs_msg.critical_speeds[0].rpm = math.inf
    with pytest.raises(messages.MessageFormatError, match=r'critical_speeds\[0\]\.rpm=inf'):
        messages.decode_critical_speeds(cs_msg)
    cs_msg, _ = messages.encode_prediction_typed(onset_prediction())
    cs_msg.critical_speeds[0].family = 6
    with pytest.raises(messages.MessageFormatError, match=r'critical_speeds\[0\]\.family code'):
        messages.decode_critical_speeds(cs_msg)
    camp_msg.modes[0].damping_ratio = [0.1]
    with pytest.raises(messages.MessageFormatError, match=r'modes\[0\] has .* damping ratios'):
        messages.decode_campbell(camp_msg)


def records():
    """Return speed samples and vibration blocks of one second, in time order."""
    rng = np.random.default_rng(5)
    out = []
    for k in range(8):
        stamp = 10**9 + k * 125_000_000
        out.append(SpeedSample(stamp, ('engine',), np.array([100.0 + k])))
        out.append(VibrationBlock(stamp, 1024.0, ('de_y', 'de_z'),
                                  rng.standard_normal((128, 2)).astype(np.float32), 'rig'))
    return out


def same(replayed, written):
    """Assert two record lists hold the same stamps and values."""
    assert [type(r) for r in replayed] == [type(r) for r in written]
    for got, want in zip(replayed, written):
        assert got.stamp_ns == want.stamp_ns
        if isinstance(want, VibrationBlock):
            assert got.channels == want.channels and got.sample_rate_hz == want.sample_rate_hz
            np.testing.assert_array_equal(got.samples, want.samples)
        else:
            np.testing.assert_array_equal(got.velocity_rad_s, want.velocity_rad_s)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bags_we_write_hold_the_typed_block_with_its_definition(tmp_path, storage):
    """The typed VibrationBlock is stored with its .msg; stock AnyReader and BagSource read it."""
    written = records()
    with BagRecorder(tmp_path / 'new', storage) as bag:
        for item in written:
            bag.write(item)
    with AnyReader([tmp_path / 'new']) as reader:  # no typestore of ours: the stored definition
        types = {c.topic: c.msgtype for c in reader.connections}
        blocks = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                  if c.topic == '/vibration']
    assert types == {'/speed': JOINT_STATE, '/vibration': messages.TOPIC_TYPES['vibration']}
    assert [b.sequence for b in blocks] == list(range(8))
    with BagSource(tmp_path / 'new', rate=0.0) as source:
        same(list(source), written)
    assert source.faults == {}


def test_a_bag_of_the_legacy_formats_still_replays(tmp_path):
    """A recording of PointCloud2 blocks (before rotor_monitor_msgs) gives the same records."""
    written = records()
    store = get_typestore(Stores.ROS2_KILTED)
    writer = Writer(tmp_path / 'old', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections = {kind: writer.add_connection(topic, kind, typestore=store)
                   for topic, kind in (('/speed', JOINT_STATE), ('/vibration', POINT_CLOUD))}
    for item in written:
        if isinstance(item, VibrationBlock):
            kind, msg = POINT_CLOUD, messages.encode_vibration(item)
        else:
            kind, msg = JOINT_STATE, messages.encode_speed(item)
        writer.write(connections[kind], item.stamp_ns,
                     store.serialize_cdr(to_rosbags(msg, kind, store), kind))
    writer.close()
    with BagSource(tmp_path / 'old', rate=0.0) as source:
        same(list(source), written)
    assert source.faults == {}


def test_legacy_and_typed_prediction_messages_decode_alike():
    """The MultiArray tables of old recordings and the typed messages give one Prediction."""
    prediction = onset_prediction()
    typed = messages.decode_prediction(*messages.encode_prediction_typed(prediction))
    legacy = messages.decode_prediction(*messages.encode_prediction(prediction))
    mixed = messages.decode_prediction(messages.encode_critical_speeds(
        prediction.critical_speeds), messages.encode_campbell_typed(prediction))
    for other in (legacy, mixed):
        assert other.critical_speeds == typed.critical_speeds and other.rig == typed.rig
        assert len(other.campbell.modes) == len(typed.campbell.modes)
    assert legacy.campbell.instability_onsets == [] and legacy.config_sha256 == ''
    assert mixed.campbell.instability_onsets == prediction.campbell.instability_onsets
