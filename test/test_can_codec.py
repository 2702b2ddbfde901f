"""DBC encode/decode of the tach and accelerometer frames (config/rig.dbc)."""
import math

import can
import cantools
from helpers import DBC, make_codec
import numpy as np
import pytest
from rotor_model.errors import RotorModelError
from rotor_monitor.ingest.can_codec import (
    ChannelMap,
    FrameError,
    RigCodec,
    SampleFrame,
    TachReading,
)


def test_dbc_layout_is_what_the_readme_documents():
    """Four 8-byte tach frames, a 3-sample classic and a 31-sample FD accelerometer frame."""
    db = cantools.database.load_file(DBC)
    for i in range(1, 5):
        tach = db.get_message_by_name(f'TACH_{i}')
        assert (tach.frame_id, tach.length, tach.is_fd) == (0x100 + i, 8, False)
        assert tach.get_signal_by_name('ShaftSpeed').unit == 'rpm'
    accel = db.get_message_by_name('ACCEL')
    accel_fd = db.get_message_by_name('ACCEL_FD')
    assert (accel.length, accel.is_fd, accel_fd.length, accel_fd.is_fd) == (8, False, 64, True)
    assert len([s for s in accel_fd.signals if s.name.startswith('Sample')]) == 31
    assert accel_fd.dbc.attributes['SampleRate'].value == 4096


def test_tach_round_trip_in_si_units():
    """6000 rpm and 90 deg go out as DBC raw values and come back in rad/s and rad."""
    codec = make_codec()
    speed = 6000.0 * 2 * math.pi / 60
    msg = codec.tach_message('engine', 12.5, speed, math.pi / 2, counter=300)
    assert msg.arbitration_id == 0x101 and len(msg.data) == 8
    # int32 LE, 0.01 rpm per bit
    assert int.from_bytes(msg.data[0:4], 'little', signed=True) == 600000
    (reading,) = codec.decode(msg)
    assert isinstance(reading, TachReading)
    assert reading.shaft == 'engine' and reading.stamp_ns == 12_500_000_000
    assert reading.speed_rad_s == pytest.approx(speed, abs=0.01 * 2 * math.pi / 60)
    assert reading.angle_rad == pytest.approx(math.pi / 2, abs=2 * math.pi / 65536)
    assert reading.counter == 300 % 256
    no_angle = codec.decode(codec.tach_message('dyno', 0.0, 10.0))[0]
    assert no_angle.shaft == 'dyno' and math.isnan(no_angle.angle_rad)


def test_sample_frames_round_trip_with_quantisation_and_clipping():
    """Samples come back within half a bit (0.005 m/s^2); beyond range they clip like an ADC."""
    codec = make_codec()
    rng = np.random.default_rng(1)
    samples = rng.normal(0.0, 20.0, 31)
    samples[3] = 500.0
    msg = codec.sample_message('de_z', 1.0, 257, samples)
    assert msg.is_fd and msg.arbitration_id == 0x280 and len(msg.data) == 64
    (frame,) = codec.decode(msg)
    assert isinstance(frame, SampleFrame)
    assert (frame.sensor, frame.sequence, frame.modulus) == ('de_z', 1, 256)
    assert frame.sample_rate_hz == 4096.0 and frame.samples.dtype == np.float32
    expected = np.clip(samples, -163.84, 163.835)
    np.testing.assert_allclose(frame.samples, expected, atol=0.0025 + 1e-5)
    assert codec.samples_per_frame('nde_y') == 3
    assert codec.samples_per_frame('de_y') == 31


def test_sample_rate_parameter_overrides_the_dbc():
    """An explicit sample_rate wins over the DBC SampleRate attribute."""
    assert make_codec(rate=25600.0).sample_rate_hz('de_y') == 25600.0


@pytest.mark.parametrize('msg, kind', [
    (can.Message(arbitration_id=0x7FF, is_extended_id=False, data=bytes(8)), 'unknown_id'),
    (can.Message(arbitration_id=0x101, is_extended_id=False, data=bytes(5)), 'wrong_dlc'),
    (can.Message(arbitration_id=0x280, is_extended_id=False, is_fd=True,
                 data=bytes([9]) + bytes(63)),
     'unknown_channel'),
    (can.Message(arbitration_id=0x20000040, is_error_frame=True, data=bytes(8)), 'error_frame'),
    (can.Message(arbitration_id=0x101, is_extended_id=False, is_remote_frame=True,
                 dlc=8), 'remote_frame'),
])
def test_bad_frames_raise_a_counted_kind(msg, kind):
    """Each kind of bad frame raises FrameError with its kind, never another exception."""
    with pytest.raises(FrameError) as err:
        make_codec().decode(msg)
    assert err.value.kind == kind


@pytest.mark.parametrize('speed, vibration, words', [
    (['engine=NOPE'], [], 'no message'),
    (['engine=TACH_1.Nope'], [], 'no signal'),
    (['engine TACH_1'], [], 'SHAFT=MESSAGE'),
    (['engine=TACH_1', 'engine=TACH_2'], [], 'mapped twice'),
    ([], ['de_y=ACCEL_FD'], 'CHANNEL_ID'),
    ([], ['de_y=ACCEL_FD:0', 'de_z=ACCEL_FD:0'], 'already mapped'),
    ([], ['de_y=TACH_1:0'], 'no sample signals'),
])
def test_bad_channel_maps_are_rejected_with_the_reason(speed, vibration, words):
    """A wrong mapping is a RotorModelError naming the entry and what is allowed."""
    with pytest.raises(RotorModelError, match=words):
        RigCodec.from_file(DBC, ChannelMap.parse(speed, vibration))


def test_rig_dbc_with_its_own_signal_names(tmp_path):
    """A rig's own DBC: speeds in Hz in one frame, samples in g without a channel id."""
    dbc = tmp_path / 'own.dbc'
    dbc.write_text(
        'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\n'
        'BO_ 1024 DRIVE: 8 ECU\n'
        ' SG_ EngSpeedHz : 0|16@1+ (0.1,0) [0|6553.5] "Hz" ECU\n'
        ' SG_ DynoSpeedHz : 16|16@1+ (0.1,0) [0|6553.5] "Hz" ECU\n\n'
        'BO_ 1025 VIB_PB: 8 ECU\n'
        ' SG_ Seq : 0|8@1+ (1,0) [0|255] "" ECU\n'
        ' SG_ A2 : 24|16@1- (0.001,0) [-32.768|32.767] "g" ECU\n'
        ' SG_ A1 : 8|16@1- (0.001,0) [-32.768|32.767] "g" ECU\n')
    names = ChannelMap.parse(['engine=DRIVE.EngSpeedHz', 'dyno=DRIVE.DynoSpeedHz'],
                             ['pb_y=VIB_PB'], 2000.0)
    channel_map = ChannelMap(names.speeds, names.sensors, 2000.0,
                             names.signals.__class__(sequence='Seq', sample_prefix='A'))
    codec = RigCodec.from_file(dbc, channel_map)
    data = (500).to_bytes(2, 'little') + (250).to_bytes(2, 'little') + bytes(4)
    drive = can.Message(arbitration_id=1024, is_extended_id=False, data=data, timestamp=2.0)
    engine, dyno = codec.decode(drive)
    assert engine.speed_rad_s == pytest.approx(2 * math.pi * 50.0)
    assert dyno.speed_rad_s == pytest.approx(2 * math.pi * 25.0)
    vib = bytes([7]) + (1000).to_bytes(2, 'little', signed=True) + \
        (-500).to_bytes(2, 'little', signed=True) + bytes(3)
    (frame,) = codec.decode(can.Message(arbitration_id=1025, is_extended_id=False, data=vib))
    assert frame.sensor == 'pb_y' and frame.sequence == 7
    np.testing.assert_allclose(frame.samples, [9.80665, -4.903325], rtol=1e-6)
