"""Block assembly from CAN frames: sample-clock stamps, gaps, duplicates, bad traffic."""
import math

import can
from helpers import FRAME_FS as FS
from helpers import make_codec, sample_frames
import numpy as np
import pytest
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.records import SpeedSample, VibrationBlock

SPF = 31
SINGLE = ('de_y=ACCEL_FD:0', 'nde_y=ACCEL:0')


def run(assembler, msgs):
    """Feed every message, then flush; return the vibration blocks."""
    out = [r for m in msgs for r in assembler.feed(m)] + assembler.flush()
    return [r for r in out if isinstance(r, VibrationBlock)]


def test_blocks_follow_the_sample_clock_not_the_arrival_jitter():
    """With 0..2 ms arrival latency, block stamps stay within 0.3 ms of the true sample times."""
    codec = make_codec(SINGLE)
    rng = np.random.default_rng(3)
    msgs, samples = sample_frames(codec, 400, latency=rng.uniform(0, 2e-3, 400))
    blocks = run(BlockAssembler(codec, block_size=1000), msgs)
    sizes = [b.samples.shape[0] for b in blocks]
    assert sizes[:-1] == [1000] * 12 and sum(sizes) == 400 * SPF
    stamps = np.array([b.stamp_ns for b in blocks]) * 1e-9
    true = 100.0 + np.arange(len(blocks)) * 1000 / FS
    assert np.max(np.abs(stamps - true)) < 0.3e-3
    np.testing.assert_allclose(np.concatenate([b.samples[:, 0] for b in blocks]), samples,
                               atol=0.0026)
    assert blocks[0].channels == ('de_y',) and blocks[0].sample_rate_hz == FS


def test_gap_flushes_the_block_and_the_next_starts_after_the_hole():
    """Three lost frames: one gap, three missing frames, next stamp 3 frames later."""
    codec = make_codec(SINGLE)
    msgs, _ = sample_frames(codec, 100)
    assembler = BlockAssembler(codec, block_size=310)
    blocks = run(assembler, msgs[:50] + msgs[53:])
    counters = assembler.counters
    assert (counters.sequence_gaps, counters.missing_frames) == (1, 3)
    starts = np.array([b.stamp_ns for b in blocks]) * 1e-9 - 100.0
    ends = starts + np.array([b.samples.shape[0] for b in blocks]) / FS
    holes = starts[1:] - ends[:-1]
    assert np.sum(holes > 1e-6) == 1
    assert holes.max() == pytest.approx(3 * SPF / FS, abs=1e-6)


def test_gap_longer_than_the_counter_wrap_is_measured_from_the_frame_times():
    """300 lost frames with an 8-bit counter are counted as 300, not 300 - 256."""
    codec = make_codec(SINGLE)
    msgs, _ = sample_frames(codec, 400)
    assembler = BlockAssembler(codec, block_size=1024)
    blocks = run(assembler, msgs[:50] + msgs[350:])
    assert assembler.counters.missing_frames == 300
    assert blocks[-1].stamp_ns * 1e-9 + blocks[-1].samples.shape[0] / FS == \
        pytest.approx(100.0 + 400 * SPF / FS, abs=1e-5)


def test_duplicates_and_out_of_order_frames_are_dropped_and_counted():
    """A repeated frame and a swapped pair never reach a block; counts say what happened."""
    codec = make_codec(SINGLE)
    msgs, samples = sample_frames(codec, 60)
    stream = msgs[:20] + [msgs[19]] + msgs[20:30] + [msgs[31], msgs[30]] + msgs[32:]
    assembler = BlockAssembler(codec, block_size=2048)
    blocks = run(assembler, stream)
    counters = assembler.counters
    assert counters.duplicates == 1
    # frame 31 before 30: a one-frame gap, then 30 arrives late
    assert (counters.sequence_gaps, counters.missing_frames, counters.out_of_order) == (1, 1, 1)
    total = sum(b.samples.shape[0] for b in blocks)
    assert total == 59 * SPF


def test_bad_traffic_is_counted_and_never_raises():
    """Unknown ids, wrong DLC, unmapped channels, error frames and bus-off go to the counters."""
    codec = make_codec(SINGLE)
    msgs, _ = sample_frames(codec, 40)
    junk = [
        can.Message(arbitration_id=0x555, is_extended_id=False, data=bytes(8)),
        can.Message(arbitration_id=0x280, is_extended_id=False, is_fd=True, data=bytes(12)),
        can.Message(arbitration_id=0x280, is_extended_id=False, is_fd=True,
                    data=bytes([42]) + bytes(63)),
        can.Message(arbitration_id=0x040, is_error_frame=True, data=bytes(8)),
        can.Message(arbitration_id=0x004, is_error_frame=True, data=bytes(8)),
    ]
    stream = msgs[:10] + junk + msgs[10:]
    assembler = BlockAssembler(codec, block_size=SPF * 8)
    blocks = run(assembler, stream)
    counters = assembler.counters
    assert (counters.unknown_id, counters.wrong_dlc, counters.unknown_channel) == (1, 1, 1)
    assert (counters.error_frame, counters.bus_off) == (2, 1)
    assert counters.dropped == 5 and counters.frames == 45
    assert sum(b.samples.shape[0] for b in blocks) == 40 * SPF
    assert counters.sequence_gaps == 0


def test_a_clock_jump_reanchors_the_channel():
    """A frame 1 s off its predicted time re-anchors the sample clock (counted as a resync)."""
    codec = make_codec(SINGLE)
    msgs, _ = sample_frames(codec, 40)
    late = [can.Message(timestamp=m.timestamp + 1.0, arbitration_id=m.arbitration_id,
                        is_extended_id=False, is_fd=True, data=m.data) for m in msgs[20:]]
    assembler = BlockAssembler(codec, block_size=SPF * 10)
    blocks = run(assembler, msgs[:20] + late)
    assert assembler.counters.resyncs == 1
    assert blocks[-1].stamp_ns * 1e-9 == pytest.approx(100.0 + 1.0 + 30 * SPF / FS, abs=1e-5)


def test_speed_samples_carry_every_fresh_shaft_on_the_reference_frames():
    """Engine (reference) frames emit a SpeedSample of engine and dyno; lost tach frames count."""
    codec = make_codec(SINGLE)
    assembler = BlockAssembler(codec, speed_timeout_s=0.05)
    out = []
    for k in range(20):
        t = 10.0 + 0.01 * k
        if k != 7:
            out += assembler.feed(codec.tach_message('dyno', t, 50.0, math.nan, k))
        out += assembler.feed(codec.tach_message('engine', t + 1e-4, 100.0 + k, 0.5, k))
    assert all(isinstance(r, SpeedSample) for r in out) and len(out) == 20
    assert out[0].names == ('engine', 'dyno')
    assert out[5].velocity_rad_s == pytest.approx([105.0, 50.0], abs=0.002)
    assert out[5].position_rad[0] == pytest.approx(0.5, abs=1e-4)
    assert math.isnan(out[5].position_rad[1])
    assert assembler.counters.tach_missing == 1
    # dyno silent for longer than the timeout: the sample only has the engine
    out = assembler.feed(codec.tach_message('engine', 11.0, 100.0, 0.5, 21))
    assert out[0].names == ('engine',)


def test_channels_of_one_adc_share_aligned_blocks_and_a_lost_frame_is_nan():
    """de_y and de_z (one ACCEL_FD message) fill (N, 2) blocks; a lost de_z frame is NaN."""
    codec = make_codec(('de_y=ACCEL_FD:0', 'de_z=ACCEL_FD:1'))
    y, samples = sample_frames(codec, 100, 'de_y')
    z, _ = sample_frames(codec, 100, 'de_z', latency=np.full(100, 3e-4))
    stream = [m for pair in zip(y, z) for m in pair]
    del stream[2 * 40 + 1]
    assembler = BlockAssembler(codec, block_size=620)
    blocks = run(assembler, stream)
    assert all(b.channels == ('de_y', 'de_z') for b in blocks)
    assert [b.samples.shape for b in blocks] == [(620, 2)] * 5
    np.testing.assert_allclose(np.diff([b.stamp_ns for b in blocks]), 620 / FS * 1e9, atol=1e3)
    data = np.concatenate([b.samples for b in blocks])
    np.testing.assert_allclose(data[:, 0], samples, atol=0.0026)
    lost = np.flatnonzero(np.isnan(data[:, 1]))
    np.testing.assert_array_equal(lost, np.arange(40 * SPF, 41 * SPF))
    assert (assembler.counters.sequence_gaps, assembler.counters.missing_frames) == (1, 1)
