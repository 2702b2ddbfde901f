"""
The comparator core under a flood of hostile records interleaved with valid ones.

Far-future and far-past stamps, time running backwards, duplicates, NaN
speeds, implausible jumps and ever new channel names are rejected and
counted; the valid records in between give the same alarm history as
without the flood, ``blocks_processed`` keeps moving and no sensor goes
falsely STALE. Counts and events only: nothing here depends on timing.
"""
from dataclasses import replace

from helpers import resonance_blocks, sample_prediction
import numpy as np
import pytest
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig, MAX_CHANNELS
from rotor_monitor.analysis.dsp import SpectrumConfig
from rotor_monitor.ingest.stamp_window import FUTURE, JUMPS, PAST, StampWindow, StampWindowConfig
from rotor_monitor.records import OK, SpeedSample, STALE, WARN

S = 1_000_000_000
CONFIG = ComparatorConfig(spectrum=SpectrumConfig(nperseg=1024, averages=2))


def valid_records(seconds=6.0, rpm=2880.0):
    """Return (speed, block) pairs of a run held inside the 48 Hz mode's critical margin."""
    return list(resonance_blocks(48.0, seconds, rpm, start_s=1_767_225_600.0))


def run(comparator, pairs, hostile=()):
    """Feed ``pairs`` with a clock tick after each; hostile records before pair i."""
    events = []
    bad = dict(hostile)
    for i, (speed, block) in enumerate(pairs):
        for record in bad.get(i, ()):
            feed = comparator.on_speed if isinstance(record, SpeedSample) else \
                comparator.on_vibration
            out = feed(record)
            assert out.rejected, record
        events += comparator.on_speed(speed).events
        events += comparator.on_vibration(block).events
        events += comparator.tick(block.stamp_ns + block.duration_ns).events
    return events


def hostile_records(pairs):
    """Return {i: [records]}: every kind of bad stamp or speed among the valid pairs."""
    out = {}
    for i, (speed, block) in enumerate(pairs):
        if i < 2 or i % 3:
            continue
        prev_speed, prev_block = pairs[i - 1]
        out[i] = [
            replace(block, stamp_ns=block.stamp_ns + 10 ** 6 * S),      # +1e6 s
            replace(block, stamp_ns=0),                                  # 1970
            replace(speed, stamp_ns=speed.stamp_ns + 10 ** 6 * S),
            replace(speed, stamp_ns=-speed.stamp_ns),
            replace(prev_block),                                         # duplicate
            replace(prev_speed),                                         # duplicate
            replace(speed, velocity_rad_s=np.array([np.nan])),
            replace(speed, stamp_ns=prev_speed.stamp_ns - S // 2),       # backwards
        ]
    return out


def test_flood_of_bad_stamps_changes_nothing_but_the_counts():
    """The alarm history of the valid records is the one without the flood; all is counted."""
    pairs = valid_records()
    clean = Comparator(CONFIG)
    clean.on_prediction(sample_prediction())
    clean_events = run(clean, pairs)
    flooded = Comparator(CONFIG)
    flooded.on_prediction(sample_prediction())
    hostile = hostile_records(pairs)
    events = run(flooded, pairs, hostile)
    assert [(e.source, e.level, e.kind) for e in events] == \
        [(e.source, e.level, e.kind) for e in clean_events]
    assert any(e.source == 'critical_speed' and e.level == WARN for e in events)
    assert flooded.blocks_processed == clean.blocks_processed == len(pairs)
    n = len(hostile)
    assert flooded.stamps.counts['vibration'][FUTURE] == n
    assert flooded.stamps.counts['vibration'][PAST] == n
    assert flooded.stamps.counts['speed'][FUTURE] == flooded.stamps.counts['speed'][PAST] == n
    assert flooded.health.speed['nonfinite'] == n
    assert flooded.health.speed['time_backwards'] == 2 * n  # duplicates and backwards
    assert flooded.health.stream['time_backwards'] == n
    levels = dict(flooded.level_key())
    assert levels['sensor_health/speed'] != STALE
    assert all(levels[f'sensor_health/{c}'] != STALE for c in ('de_y', 'de_z'))


def test_one_far_future_block_does_not_blind_monitoring():
    """The block that froze blocks_processed and made the speed STALE is one rejection."""
    pairs = valid_records(4.0)
    comparator = Comparator(CONFIG)
    comparator.on_prediction(sample_prediction())
    run(comparator, pairs[:5])
    _, block = pairs[5]
    out = comparator.on_vibration(replace(block, stamp_ns=block.stamp_ns + 10 ** 6 * S))
    assert out.rejected == FUTURE
    run(comparator, pairs[5:])
    assert comparator.blocks_processed == len(pairs)
    levels = dict(comparator.level_key())
    assert levels['sensor_health/speed'] in (OK, WARN)
    assert levels['sensor_health/de_y'] == OK


def test_new_channel_names_do_not_grow_the_comparator():
    """A flood of blocks with ever new channel names stops at MAX_CHANNELS monitors."""
    comparator = Comparator(CONFIG)
    speed, block = valid_records(1.0)[0]
    rejected = 0
    for i in range(MAX_CHANNELS + 50):
        out = comparator.on_vibration(replace(block, channels=(f'x{i}', f'y{i}')))
        rejected += out.rejected == 'channel_limit'
    assert len(comparator.levels) <= MAX_CHANNELS and rejected >= 50
    assert len(comparator.health.channels) <= MAX_CHANNELS


def test_stamp_window_follows_a_real_change_of_time_base_only():
    """Sporadic far-off stamps never move the reference; `settle` consistent ones do."""
    window = StampWindow(StampWindowConfig(window_s=10.0, settle=5))
    window.tick(1000 * S)
    assert window.check('t', 1001 * S) == ''
    for k in range(20):  # a far-future stamp between good ones, twenty times
        assert window.check('t', 10 ** 9 * S) == FUTURE
        assert window.check('t', (1001 + k % 5) * S) == ''
    assert window.counts['t'][FUTURE] == 20 and window.counts['t'][JUMPS] == 0
    # A DAQ whose clock runs 3600 s behind: five records agree, then they are used.
    kinds = [window.check('t', (1000 - 3600 + k) * S) for k in range(6)]
    assert kinds == [PAST] * 4 + ['', '']
    assert window.counts['t'][JUMPS] == 1
    window.tick(1010 * S)
    assert window.check('t', (1010 - 3600) * S) == ''


@pytest.mark.parametrize('field, value', [('window_s', 0.0), ('window_s', float('nan')),
                                          ('settle', 0)])
def test_stamp_window_config_is_checked(field, value):
    """A window that cannot work is refused naming the field."""
    with pytest.raises(ValueError, match=field):
        StampWindowConfig(**{field: value})


def test_memory_stays_flat_under_a_flood_of_rejected_records():
    """Ten times more rejected records cost no more memory than the first 300."""
    import tracemalloc
    pairs = valid_records(1.0)
    comparator = Comparator(CONFIG)
    comparator.on_prediction(sample_prediction())
    run(comparator, pairs)
    speed, block = pairs[-1]
    far = replace(block, stamp_ns=block.stamp_ns + 10 ** 6 * S)
    nan = replace(speed, stamp_ns=speed.stamp_ns + 1, velocity_rad_s=np.array([np.nan]))

    def flood(n):
        for _ in range(n):
            assert comparator.on_vibration(far).rejected == FUTURE
            assert comparator.on_vibration(block).rejected == 'time_backwards'
            assert comparator.on_speed(nan).rejected == 'nonfinite'
    tracemalloc.start()
    try:
        flood(300)
        first, _ = tracemalloc.get_traced_memory()
        flood(3000)
        after, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert after - first < 64 * 1024, (first, after)
    assert comparator.stamps.counts['vibration'][FUTURE] == 3300
