"""
The fast order-tracking paths give what the per-block path gives (issue 15, order process).

Offline the tracker resamples several blocks at once (``resample_samples``,
:meth:`OrderTracker.flush` at the end) and the replay adds order points to
the store in batches; these tests hold them to the live per-block path on
closed-form and random signals, across speed gaps, vibration gaps and a
rate/channel change (the caches built per rate must follow it).
"""
import math

import numpy as np
from rotor_monitor.analysis.order_store import OrderTrackStore, SpeedBins
from rotor_monitor.analysis.order_tracking import OrderTracker, OrderTrackingConfig
from rotor_monitor.offline import order_replay
from rotor_monitor.records import SpeedSample, VibrationBlock

T0 = 1_700_000_000 * 1_000_000_000
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def ramp(t):
    """Return (omega rad/s, theta rad) of a 600 -> 2400 rpm ramp over 6 s."""
    w0, w1 = 600.0 / RPM_PER_RAD_S, 2400.0 / RPM_PER_RAD_S
    return w0 + (w1 - w0) * t / 6.0, w0 * t + (w1 - w0) * t ** 2 / 12.0


def stream(fs, duration, block, channels=('a', 'b'), noise=0.0, speed_gap=None,
           vibration_gap=None, t_start=0.0, seed=0):
    """
    Return the records (in arrival order) of a ramp: speed at 100 Hz, blocks of ``block``.

    Signal 3 cos(2 theta + 0.7) + cos(0.5 theta) (+ noise) on every channel, sign
    alternating; ``speed_gap`` / ``vibration_gap`` (start, end) s leave records out.
    """
    rng = np.random.default_rng(seed)
    t = t_start + np.arange(int(duration * fs)) / fs
    theta = ramp(t)[1]
    x = 3.0 * np.cos(2.0 * theta + 0.7) + np.cos(0.5 * theta)
    data = np.stack([x * (-1) ** k for k in range(len(channels))], axis=1)
    data = data + noise * rng.standard_normal(data.shape)
    speed_t = np.arange(t_start, t_start + duration, 0.01)
    records, s = [], 0
    for start in range(0, t.size, block):
        t_block = t[start]
        while s < speed_t.size and speed_t[s] <= t_block + 0.05:
            if speed_gap is None or not speed_gap[0] <= speed_t[s] < speed_gap[1]:
                w, th = ramp(speed_t[s])
                records.append(SpeedSample(T0 + int(round(speed_t[s] * 1e9)), ('engine',),
                                           np.array([w]), np.array([th % (2 * math.pi)])))
            s += 1
        if vibration_gap is None or not vibration_gap[0] <= t_block < vibration_gap[1]:
            records.append(VibrationBlock(T0 + int(round(t_block * 1e9)), fs, channels,
                                          data[start:start + block].astype(np.float32)))
    return records


def track(records, resample_samples=0):
    """
    Feed records to a fresh tracker; return it, its points and spectra.

    Offline use: speed samples only recorded, the blocks resample (every
    block, or every ``resample_samples`` and at the end, flushed).
    """
    tracker = OrderTracker((0.5, 1.0, 1.5, 2.0), OrderTrackingConfig())
    tracker.resample_samples = resample_samples
    points, spectra = [], []
    for record in records:
        if isinstance(record, SpeedSample):
            tracker.record_speed(record)
        else:
            out = tracker.on_vibration(record)
            points += out.points
            spectra += out.spectra
    if resample_samples:
        out = tracker.flush()
        points += out.points
        spectra += out.spectra
    return tracker, points, spectra


def assert_same(a, b):
    """Two runs' (tracker, points, spectra) agree: counts exactly, values to rounding."""
    (ta, pa, sa), (tb, pb, sb) = a, b
    assert ta.counters == tb.counters
    assert [p.stamp_ns for p in pa] == [p.stamp_ns for p in pb]
    assert [p.direction for p in pa] == [p.direction for p in pb]
    np.testing.assert_allclose([p.speed_rpm for p in pa], [p.speed_rpm for p in pb], rtol=1e-9)
    np.testing.assert_allclose(np.array([p.amplitude for p in pa]),
                               np.array([p.amplitude for p in pb]), rtol=1e-9, atol=1e-11)
    assert [s.stamp_ns for s in sa] == [s.stamp_ns for s in sb]
    np.testing.assert_allclose(np.array([s.amplitude for s in sa]),
                               np.array([s.amplitude for s in sb]), rtol=1e-9, atol=1e-11)


def test_chunked_resampling_gives_the_per_block_points_and_spectra():
    """Several blocks resampled at once: the points and spectra of one block at a time."""
    records = stream(8000.0, 6.0, 1000, noise=0.3)
    per_block = track(records)
    assert per_block[0].counters['points'] > 100 and per_block[2]
    for chunk in (3000, 16384):
        assert_same(track(records, chunk), per_block)


def test_chunked_resampling_across_speed_and_vibration_gaps():
    """A speed gap (angle restart) and a hole in the vibration: chunked == per block."""
    records = stream(8000.0, 6.0, 777, speed_gap=(2.0, 3.3), vibration_gap=(4.0, 4.4), seed=1)
    per_block = track(records)
    assert per_block[0].counters['restarts'] >= 2
    assert_same(track(records, 16384), per_block)


def test_rate_and_channel_change_rebuild_the_per_rate_caches():
    """After a rate and channel change the tracker tracks as a fresh one would."""
    second = stream(10000.0, 3.0, 4096, channels=('x', 'y', 'z'), t_start=3.0, seed=2)
    changed = stream(8000.0, 3.0, 1024) + second
    fresh = track(second, 16384)
    both = track(changed, 16384)
    n = len(fresh[1])
    assert n > 50
    late = [p for p in both[1] if p.stamp_ns >= fresh[1][0].stamp_ns]
    assert [p.stamp_ns for p in late] == [p.stamp_ns for p in fresh[1]]
    np.testing.assert_allclose(np.array([p.amplitude for p in late]),
                               np.array([p.amplitude for p in fresh[1]]), rtol=1e-9, atol=1e-11)
    # And the 2nd order reads its closed form on the new channels.
    np.testing.assert_allclose(np.abs(np.array([p.amplitude[3] for p in late])), 3.0, rtol=1e-2)


def test_fast_samples_before_a_slow_stretch_are_tracked():
    """One chunk running fast, then below min_speed_rpm, then fast: both fast parts give points."""
    fs, duration = 4096.0, 2.4  # speed samples all in the speed record (256)
    speed_t = np.arange(0.0, duration, 0.01)
    rpm = np.interp(speed_t, [0.0, 0.8, 0.9, 1.4, 1.5, 2.4], [900, 900, 30, 30, 900, 900])
    omega = rpm / RPM_PER_RAD_S
    t = np.arange(int(duration * fs)) / fs
    # The angle the tracker integrates (trapezoid of the speed samples, linear in between).
    theta_s = np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * 0.01)])
    theta = np.interp(t, speed_t, theta_s)
    x = (2.0 * np.cos(theta))[:, None].astype(np.float32)
    records = [SpeedSample(T0 + int(round(ts * 1e9)), ('engine',), np.array([w]))
               for ts, w in zip(speed_t, omega)]
    records.append(VibrationBlock(T0, fs, ('a',), x))  # one block: one chunk
    _, points, _ = track(records)
    stamps = np.array([(p.stamp_ns - T0) / 1e9 for p in points])
    assert np.any(stamps < 0.8) and np.any(stamps > 1.5)
    assert not np.any((stamps > 1.0) & (stamps < 1.4))
    early = np.array([abs(p.amplitude[1, 0]) for p, s in zip(points, stamps) if s < 0.75])
    np.testing.assert_allclose(early, 2.0, rtol=2e-2)


def test_point_batches_give_the_sums_of_one_store_call_per_block():
    """Order points queued POINT_BATCH at a time give bit-identical store sums."""
    records = stream(8000.0, 6.0, 1000, noise=0.5, seed=3)
    tracker = OrderTracker((0.5, 1.0, 1.5, 2.0), OrderTrackingConfig())
    bins = SpeedBins(60.0, 4000.0, 2.0)
    direct = OrderTrackStore(tracker.orders, ('a', 'b'), bins)
    batched = OrderTrackStore(tracker.orders, ('a', 'b'), bins)
    queue = order_replay._PointRows()
    rng = np.random.default_rng(4)
    for record in records:
        if isinstance(record, SpeedSample):
            tracker.on_speed(record)
            continue
        points = tracker.on_vibration(record).points
        if points:
            valid = rng.random((len(points), 2)) > 0.2
            direct.add_points(points, tracker.channels, valid)
            queue.add(points, tracker.channels, valid, batched)
    queue.flush(batched)
    assert direct.count.sum() > 100
    for name in ('count', 'rpm_sum', 'vector_sum', 'modulus_sum'):
        assert np.array_equal(getattr(direct, name), getattr(batched, name)), name
    assert direct.outside == batched.outside
