"""Computed order tracking against closed forms: pure orders at a varying speed."""
import math

import numpy as np
import pytest
from rotor_model.errors import ConfigError
from rotor_monitor.analysis.angle_resampling import boxcar_gain, resample_to_angle
from rotor_monitor.analysis.order_store import OrderTrackStore, SpeedBins
from rotor_monitor.analysis.order_tracking import OrderPoint, OrderTracker, OrderTrackingConfig
from rotor_monitor.analysis.shaft_angle import ShaftAngle
from rotor_monitor.records import SpeedSample, VibrationBlock

FS = 8192.0
T0 = 1_700_000_000 * 1_000_000_000
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def speed_law(t):
    """Return (omega rad/s, theta rad) of a 600 -> 3000 rpm ramp with a 0.5 Hz wobble."""
    w0, w1, duration = 600.0 / RPM_PER_RAD_S, 3000.0 / RPM_PER_RAD_S, 12.0
    wobble = 4.0
    omega = w0 + (w1 - w0) * t / duration + wobble * np.sin(math.pi * t)
    theta = w0 * t + (w1 - w0) * t ** 2 / (2 * duration) + wobble / math.pi * (
        1.0 - np.cos(math.pi * t))
    return omega, theta


def run(signal, duration=12.0, block=1000, tach=True, orders=(0.5, 1.0, 1.5, 2.0),
        gap=None, speed_dt=0.01):
    """Feed a signal(theta, t) -> (n, n_ch) through an OrderTracker; return (points, tracker)."""
    t = np.arange(int(duration * FS)) / FS
    omega, theta = speed_law(t)
    x = signal(theta, t)
    tracker = OrderTracker(orders, OrderTrackingConfig())
    speed_t = np.arange(0.0, duration, speed_dt)
    speed_w, speed_theta = speed_law(speed_t)
    points, s = [], 0
    for start in range(0, t.size, block):
        t_block = start / FS
        while s < speed_t.size and speed_t[s] <= t_block + 0.05:
            position = np.array([speed_theta[s] % (2 * math.pi)]) if tach else None
            points += tracker.on_speed(SpeedSample(
                T0 + int(round(speed_t[s] * 1e9)), ('engine',), np.array([speed_w[s]]),
                position)).points
            s += 1
        if gap is not None and gap[0] <= t_block < gap[1]:
            continue
        points += tracker.on_vibration(VibrationBlock(
            T0 + int(round(t_block * 1e9)), FS, ('a', 'b'),
            x[start:start + block].astype(np.float32))).points
    return points, tracker


def two_channels(theta, t):
    """Return 3 cos(2 theta + 0.7) + 1 cos(0.5 theta) on 'a' and its negative on 'b'."""
    x = 3.0 * np.cos(2.0 * theta + 0.7) + np.cos(0.5 * theta)
    return np.stack([x, -x], axis=1)


def test_pure_order_amplitude_phase_speed_with_tach():
    """A 2nd-order cosine at a ramping, wobbling speed reads its amplitude, phase and speed."""
    points, tracker = run(two_channels)
    assert len(points) > 300
    amp = np.array([p.amplitude[3] for p in points])
    assert np.abs(np.abs(amp[:, 0]) - 3.0).max() < 3e-3 * 3.0
    assert np.abs(np.angle(amp[:, 0] * np.exp(-0.7j))).max() < 2e-3
    # Channel b is the negative of a: phase differs by 180 deg.
    assert np.abs(np.angle(-amp[:, 1] * np.exp(-0.7j))).max() < 2e-3
    half = np.array([abs(p.amplitude[0, 0]) for p in points])
    assert np.abs(half - 1.0).max() < 3e-3
    absent = np.array([abs(p.amplitude[[1, 2], 0]).max() for p in points])
    assert absent.max() < 3e-3
    stamps = np.array([(p.stamp_ns - T0) / 1e9 for p in points])
    true_rpm = speed_law(stamps)[0] * RPM_PER_RAD_S
    assert np.abs(np.array([p.speed_rpm for p in points]) / true_rpm - 1.0).max() < 5e-3
    assert {p.phase_reference for p in points} == {'tach'}
    assert 'run-up' in {p.direction for p in points}


def test_integrated_angle_phase_without_tach():
    """Without a tach the phase is against the angle integrated from the first speed sample."""
    points, _ = run(two_channels, tach=False)
    amp = np.array([p.amplitude[3, 0] for p in points])
    assert np.abs(np.angle(amp * np.exp(-0.7j))).max() < 5e-3
    assert {p.phase_reference for p in points} == {'integrated'}


def test_block_size_does_not_change_results():
    """Streaming: the same stream cut into other blocks gives the same order points."""
    a, _ = run(two_channels, duration=4.0, block=1000)
    b, _ = run(two_channels, duration=4.0, block=357)
    # The last block may wait for speed that never comes: compare the common points.
    n = min(len(a), len(b))
    assert n > 50 and abs(len(a) - len(b)) <= 1
    # Block stamps are whole ns: sample times differ by < 1 ns between the cuts.
    np.testing.assert_allclose(np.array([p.amplitude for p in a[:n]]),
                               np.array([p.amplitude for p in b[:n]]), rtol=1e-6, atol=1e-5)
    assert [p.stamp_ns for p in a[:n]] == [p.stamp_ns for p in b[:n]]


def test_gap_restarts_and_no_point_spans_it():
    """A hole in the vibration restarts the angle buffer; points resume after it."""
    points, tracker = run(two_channels, duration=6.0, gap=(2.0, 2.5))
    block_s = 1000 / FS
    hole = (math.ceil(2.0 / block_s) * block_s, math.ceil(2.5 / block_s) * block_s)
    stamps = np.array([(p.stamp_ns - T0) / 1e9 for p in points])
    half_window = np.array([1.0 / (p.speed_rpm / 60.0) for p in points])  # 2 revs / 2
    assert tracker.counters['restarts'] >= 1
    outside = (stamps + half_window <= hole[0] + 1e-3) | (stamps - half_window >= hole[1] - 1e-3)
    assert outside.all()
    assert np.any(stamps > 3.0)
    amp = np.array([abs(p.amplitude[3, 0]) for p in points])
    assert np.abs(amp - 3.0).max() < 1e-2


def test_vibration_without_speed_is_bounded():
    """Vibration with no speed never grows the buffers: the untrackable samples are dropped."""
    tracker = OrderTracker([1.0])
    block = np.zeros((1024, 1), np.float32)
    for k in range(200):
        tracker.on_vibration(VibrationBlock(T0 + int(k * 1024 / FS * 1e9), FS, ('a',), block))
    assert tracker.counters['dropped_samples'] >= 200 * 1024 - 2 * FS * 1.0 - 1024
    assert tracker.counters['points'] == 0


def test_resample_is_exact_bin_mean_and_boxcar_gain():
    """Bin means of a linear signal are exact; a sinusoid's bin means follow sinc(o/spr)."""
    theta = np.sort(np.random.default_rng(0).uniform(0, 10, 2000))
    theta[0], theta[-1] = 0.0, 10.0
    grid = np.linspace(0.5, 9.5, 37)
    linear = resample_to_angle(theta, (2.0 * theta + 1.0)[:, None], grid)[:, 0]
    np.testing.assert_allclose(linear, 2.0 * 0.5 * (grid[1:] + grid[:-1]) + 1.0, rtol=1e-12)
    spr, order = 16, 3.0
    theta = np.linspace(0, 4 * math.pi, 40001)
    grid = np.arange(2 * spr + 1) * 2 * math.pi / spr
    means = resample_to_angle(theta, np.cos(order * theta)[:, None], grid)[:, 0]
    centres = grid[:-1] + math.pi / spr
    np.testing.assert_allclose(means, boxcar_gain([order], spr)[0] * np.cos(order * centres),
                               atol=1e-6)


def test_shaft_angle_unwraps_tach_and_restarts_after_gap():
    """Measured angles (mod 2 pi) unwrap to a continuous angle; a long gap restarts."""
    track = ShaftAngle(max_gap_s=0.5)
    omega = 300.0
    for k in range(50):
        t = k * 0.01
        track.append(T0 + int(t * 1e9), omega, (omega * t + 0.3) % (2 * math.pi))
    times = T0 + np.array([0.1e9, 0.2e9, 0.4e9], dtype=np.int64)
    np.testing.assert_allclose(track.angle_at(times), omega * np.array([0.1, 0.2, 0.4]) + 0.3,
                               atol=1e-9)
    assert track.append(T0 + int(2e9), omega, math.nan)
    assert track.restarts == 1 and track.phase_reference == 'integrated'


def test_speed_bins_and_store_track():
    """Log speed bins index speeds; the store averages points per bin and direction."""
    bins = SpeedBins(100.0, 10000.0, 1.0)
    assert bins.index(np.array([50.0, 100.0, 1000.0, 20000.0])).tolist()[::3] == [-1, -1]
    assert bins.centres_rpm[bins.index(1000.0)] == pytest.approx(1000.0, rel=0.01)
    store = OrderTrackStore([1.0], ('a',), bins)
    for rpm, amp in ((1000.0, 2.0), (1001.0, 4.0), (2000.0, 1.0)):
        store.add(OrderPoint(0, rpm, 'run-up', np.array([1.0]), np.array([[amp + 0j]]), 'tach'))
    store.add(OrderPoint(0, 1000.0, 'coast-down', np.array([1.0]), np.array([[9.0]]), 'tach'))
    rpm, amplitude, _ = store.track(1.0, 'a', ('run-up',))
    np.testing.assert_allclose(rpm, [1000.5, 2000.0])
    np.testing.assert_allclose(amplitude, [3.0, 1.0])


@pytest.mark.parametrize('rate_rpm_s, expected', [(3.0, 'run-up'), (-3.0, 'coast-down'),
                                                  (0.0, 'steady')])
def test_slow_sweep_is_a_pass_not_steady_running(rate_rpm_s, expected):
    """A 3 rpm/s sweep (a slow-roll run-up) is a pass; constant speed is steady running."""
    tracker = OrderTracker([1.0])
    rpm0, fs, block = 1800.0, 4096.0, 2048
    directions = []
    for k in range(30):  # 15 s
        t = k * block / fs
        for s in np.arange(t, t + block / fs, 0.01):
            rpm = rpm0 + rate_rpm_s * s
            theta = (rpm0 * s + 0.5 * rate_rpm_s * s * s) / RPM_PER_RAD_S
            tracker.on_speed(SpeedSample(T0 + int(round(s * 1e9)), ('engine',),
                                         np.array([rpm / RPM_PER_RAD_S]),
                                         np.array([theta % (2 * math.pi)])))
        x = np.random.default_rng(k).standard_normal((block, 1)).astype(np.float32)
        directions += [p.direction for p in tracker.on_vibration(VibrationBlock(
            T0 + int(round(t * 1e9)), fs, ('a',), x)).points]
    later = directions[len(directions) // 2:]
    assert len(later) > 100 and set(later) == {expected}


def test_bad_orders_error_names_the_orders_given():
    """An order <= 0 is rejected naming the orders given, even from a one-shot iterator."""
    with pytest.raises(ConfigError, match=r'orders=\[2\.0, -1\.0\]: need at least one order > 0'):
        OrderTracker(iter([2.0, -1.0]))
    with pytest.raises(ConfigError, match=r'order 20 above max_order 16 of samples_per_rev=64'):
        OrderTracker((1.0, 20.0))
