"""
The per-block vibration path made cheaper (issue 15): the same numbers by cheaper means.

Shaft angle and speed of a segment's sample grid against the closed form of
a constant-acceleration run and against the per-time evaluation; the
spectrum caches against a fresh analyser after a rate or channel change;
the sensor checks against hand-made blocks; the peak picking against
scipy's find_peaks; the model-drift pairing left out only where nothing
can pair; the replay's dashboard given the live order tracks of the
segments it shows, and only those computed.
"""
from dataclasses import replace
import math

from helpers import find_peaks_reference, sample_prediction
import numpy as np
import pytest
from rotor_model.units import NS
from rotor_monitor.alarms import ModelDriftConfig, ModelDriftMonitor, SensorHealthMonitor
import rotor_monitor.alarms.model_drift as model_drift
from rotor_monitor.analysis import comparator as comparator_module
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig, ComparatorOutput
from rotor_monitor.analysis.dsp import channel_spectra, pick_peaks, SpectrumFrame
from rotor_monitor.analysis.shaft_angle import ShaftAngle
from rotor_monitor.offline.alarm_replay import AlarmReplay
from rotor_monitor.offline.series import Cascade
from rotor_monitor.offline.settings import ReplaySettings
from rotor_monitor.records import ModesAtSpeed, SpeedSample, VibrationBlock
from scipy import signal

START = 1_767_225_600 * NS
FS = 10_000.0
BLOCK = 4096
CHANNELS = ('de_y', 'de_z')


def _ramp(t_s, accel=20.0):
    """Return (angle rad, speed rad/s) of a run at ``accel`` rad/s^2 from 100 rad/s."""
    return 1.0 + 100.0 * t_s + 0.5 * accel * t_s ** 2, 100.0 + accel * t_s


def _stream(seconds=6.0, fs=FS, channels=CHANNELS, seed=0, start_s=0.0, accel=20.0):
    """Return time-ordered speed samples (100 Hz, tach angle) and blocks of a 1x + 2x run."""
    rng = np.random.default_rng(seed)
    items = []
    for t in np.arange(start_s, start_s + seconds, 0.01):
        angle, speed = _ramp(t, accel)
        items.append(SpeedSample(START + int(round(t * NS)), ('xhd',), np.array([speed]),
                                 np.array([angle % (2 * math.pi)])))
    for k in range(int(seconds * fs) // BLOCK):
        t = start_s + (k * BLOCK + np.arange(BLOCK)) / fs
        theta = _ramp(t, accel)[0]
        x = np.cos(theta)[:, None] * np.arange(1.0, len(channels) + 1.0) + \
            0.3 * np.sin(2 * theta)[:, None] + rng.normal(0.0, 0.05, (BLOCK, len(channels)))
        items.append(VibrationBlock(START + int(round(t[0] * NS)), fs, channels,
                                    x.astype(np.float32)))
    items.sort(key=lambda r: r.stamp_ns)
    return items


def _feed(comparator, items):
    """Feed ``items`` to ``comparator``; return the outputs of the blocks."""
    outputs = []
    for item in items:
        if isinstance(item, SpeedSample):
            comparator.on_speed(item)
        else:
            outputs.append(comparator.on_vibration(item))
    return outputs


def _angle_record(jitter_ns=3_000_000):
    """Return a ShaftAngle of the ramp sampled at ~100 Hz with irregular spacing (integrated)."""
    rng = np.random.default_rng(1)
    record = ShaftAngle(capacity=1024)
    t = 0.0
    while t < 5.0:
        angle, speed = _ramp(t)
        record.append(START + int(round(t * NS)), speed, angle)
        t += 0.01 + rng.integers(-jitter_ns, jitter_ns) / NS
    return record


def test_angle_of_a_sample_grid_is_the_closed_form_of_a_ramp():
    record = _angle_record()
    t = record.t[:record.size]
    # A 10 kHz grid of integer stamps from before the record to after it.
    stamps = START - NS // 5 + np.arange(int(((t[-1] - START) / NS + 0.4) * FS)) * (NS // 10_000)
    t_s = (stamps - START) / NS
    inside = (stamps >= t[0]) & (stamps <= t[-1])
    theta = record.angle_at(stamps)
    # Hermite with the speeds as slopes is exact on a quadratic angle (to float rounding);
    # the samples' stamps are rounded to the ns, as recorded.
    np.testing.assert_allclose(theta[inside], _ramp(t_s[inside])[0], rtol=0, atol=1e-6)
    # Beyond the record the angle runs on at the end speed.
    for sel, t0 in ((stamps > t[-1], (t[-1] - START) / NS), (stamps < t[0], 0.0)):
        angle0, speed0 = _ramp(t0)
        np.testing.assert_allclose(theta[sel], angle0 + speed0 * (t_s[sel] - t0), atol=1e-6)
    # The sorted-time path gives what the per-time path gives for the same times shuffled,
    # for integer stamps (the order tracker's) and float ones (the comparator's grid).
    order = np.random.default_rng(2).permutation(stamps.size)
    assert np.array_equal(theta[order], record.angle_at(stamps[order]))
    times = stamps[0] + np.arange(stamps.size) * (NS / FS)
    assert np.array_equal(record.angle_at(times)[order], record.angle_at(times[order]))
    np.testing.assert_allclose(record.angle_at(times), theta, rtol=0, atol=1e-3)


def test_speed_at_one_stamp_is_the_interpolation_over_the_whole_record():
    record = _angle_record()
    t = record.t[:record.size]
    stamps = np.concatenate([t[:40] - 1, t[:40], t[:40] + 1, t[-3:] + 5 * NS, [t[0] - NS]])
    for stamp in stamps:
        expected = np.interp(float(stamp), t.astype(np.float64), record.omega[:record.size])
        assert record.omega_at(np.asarray(stamp)) == expected
        assert record.omega_at(int(stamp)) == expected
    np.testing.assert_allclose(record.omega_at(np.asarray(START + NS)), _ramp(1.0)[1],
                               rtol=1e-7)


def test_spectra_after_a_rate_or_channel_change_are_a_fresh_analysers():
    prediction = sample_prediction()
    streams = [_stream(3.0), _stream(3.0, fs=5000.0, start_s=3.0, seed=1),
               _stream(3.0, fs=5000.0, channels=('de_z', 'nde_y', 'de_y'), start_s=6.0,
                       seed=2)]
    running = Comparator()
    running.on_prediction(prediction)
    for items in streams:
        fresh = Comparator()
        fresh.on_prediction(prediction)
        got, want = _feed(running, items), _feed(fresh, items)
        assert sum(len(o.spectra) for o in got) > 0
        block = [i for i in items if isinstance(i, VibrationBlock)][-1]
        fs = block.sample_rate_hz
        for a, b in zip(got, want):
            assert a.channels == b.channels == block.channels
            assert len(a.spectra) == len(b.spectra)
            for x, y in zip(a.spectra, b.spectra):
                assert x.stamp_ns == y.stamp_ns
                np.testing.assert_array_equal(x.freqs_hz, np.fft.rfftfreq(4096, 1.0 / fs))
                for name in ('freqs_hz', 'amplitude', 'psd', 'segment'):
                    np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
            assert [[o.velocity_rms_mm_s for o in row] for row in a.overall] == \
                [[o.velocity_rms_mm_s for o in row] for row in b.overall]


@pytest.mark.parametrize('fs', [10_000.0, 2048.0, 10_000.0])
def test_spectrum_scales_follow_the_sample_rate(fs):
    # A sine on a bin reads its amplitude, and the PSD integrates to its mean square
    # (Parseval), at every rate asked in turn (each rate's grid and scales cached apart).
    n = 4096
    f0 = 100 * fs / n
    t = np.arange(n) / fs
    x = np.stack([3.0 * np.cos(2 * np.pi * f0 * t), 0.5 * np.cos(2 * np.pi * f0 * t)])
    freqs, amplitude, psd = channel_spectra(x, fs, 'hann')
    np.testing.assert_allclose(freqs, np.fft.rfftfreq(n, 1 / fs))
    np.testing.assert_allclose(amplitude[:, 100], [3.0, 0.5], rtol=1e-12)
    w = signal.get_window('hann', n)
    np.testing.assert_allclose(psd.sum(axis=1) * (fs / n),
                               np.mean((x * w) ** 2, axis=1) / np.mean(w ** 2), rtol=1e-12)
    with pytest.raises(ValueError):
        freqs[0] = 1.0  # the cached grid is shared: read-only


def _block(columns, stamp=START):
    """Return a VibrationBlock of 1000 samples at 10 kHz from per-channel sample arrays."""
    samples = np.column_stack(columns)
    return VibrationBlock(stamp, FS, tuple(f'c{i}' for i in range(samples.shape[1])), samples)


def test_block_checks_find_each_problem_in_its_channel():
    n, full = 1000, 490.3
    noise = np.random.default_rng(3).normal(0.0, 1.0, n)
    clipped = noise.copy()
    clipped[:2] = -0.995 * full            # 0.2 % of the samples at full scale: clipped
    barely = noise.copy()
    barely[:1] = 0.995 * full              # 0.1 %: not more than clip_fraction, not clipped
    nan, inf, minus_inf = noise.copy(), noise.copy(), noise.copy()
    nan[500], inf[7], minus_inf[999] = np.nan, np.inf, -np.inf
    flat = np.full(n, 2.0)
    flat[3] += 5e-5                        # peak-to-peak 5e-5 <= 1e-4: flat-lined
    health = SensorHealthMonitor()
    check = health.check_block(_block([noise, clipped, barely, nan, inf, minus_inf, flat]))
    assert check.bad.tolist() == [False, True, False, True, True, True, True]
    assert np.isfinite(check.samples).all()
    assert check.samples[500, 3] == 0.0 and check.samples[7, 4] == 0.0
    np.testing.assert_array_equal(check.samples[:, 0], noise)
    expected = {'c1': 'clipped_blocks', 'c3': 'nonfinite_blocks', 'c4': 'nonfinite_blocks',
                'c5': 'nonfinite_blocks', 'c6': 'flat_blocks'}
    for i in range(7):
        counts = health.counters(f'c{i}')
        assert counts['blocks'] == 1
        assert {k for k, v in counts.items() if v and k != 'blocks'} == \
            ({expected[f'c{i}']} if f'c{i}' in expected else set())
    empty = SensorHealthMonitor().check_block(_block([np.zeros(0), np.zeros(0)]))
    assert empty.bad.tolist() == [True, True] and empty.samples.shape == (0, 2)


@pytest.mark.parametrize('quantum', [0.0, 0.5])
def test_peaks_are_find_peaks_peaks(quantum):
    rng = np.random.default_rng(4)
    freqs = np.fft.rfftfreq(4096, 1 / FS)
    for _ in range(50):
        centres = np.array([100.0, 400.0, 750.0]) + rng.uniform(-60.0, 60.0, 3)
        spectrum = rng.gamma(50.0, 1 / 50.0, freqs.size) * (
            1 + sum(40 * np.exp(-((freqs - c) / 4.0) ** 2) for c in centres))
        if quantum:
            spectrum = np.round(spectrum / quantum) * quantum  # plateaus and zeros
        found, values = pick_peaks(freqs, spectrum, 8, 6.0, (10.0, 1000.0))
        reference = find_peaks_reference(freqs, spectrum, 8, 6.0, (10.0, 1000.0))
        np.testing.assert_array_equal(found, reference[0])
        np.testing.assert_array_equal(values, reference[1])
        df = freqs[1] - freqs[0]
        for c in centres:
            assert np.min(np.abs(found - c)) < df  # every resonance hump, to a bin


def _modes(frequencies_hz):
    """Return ModesAtSpeed of lateral forward modes at ``frequencies_hz``."""
    n = len(frequencies_hz)
    return ModesAtSpeed(speed_rpm=3000.0, mode_index=np.arange(n),
                        frequency_hz=np.asarray(frequencies_hz, float),
                        damping_ratio=np.full(n, 0.02), family=('lateral',) * n,
                        whirl=('forward',) * n)


def test_drift_pairs_only_what_can_pair(monkeypatch):
    calls = []
    real_pair = model_drift.pair
    monkeypatch.setattr(model_drift, 'pair', lambda *a, **k: calls.append(a) or real_pair(*a, **k))
    monitor = ModelDriftMonitor(ModelDriftConfig(on_delay_s=1.0))
    modes = _modes([100.0, 300.0])
    # Peaks far (> search_pct 25 %) from every mode, or near a mode outside the band: no pairing.
    for k in range(20):
        monitor.update(START + k * NS // 5, [50.0, 170.0, 700.0], modes, [12.5], (10.0, 1000.0))
        monitor.update(START + k * NS // 5, [305.0], modes, [12.5], (10.0, 200.0))
    assert not calls and monitor.status().values == {}
    # A peak 8 % above the 100 Hz mode pairs (within its tolerance) and raises the drift WARN.
    for k in range(20, 40):
        monitor.update(START + k * NS // 5, [108.0, 700.0], modes, [12.5], (10.0, 1000.0))
    assert len(calls) == 20
    status = monitor.status()
    assert status.level == model_drift.WARN and float(status.values['mode_0_error_pct']) == 8.0
    # Just inside search_pct of a mode, the pairing is asked (its tolerance decides).
    monitor.update(START + 50 * NS, [300.0 * 1.2499], modes, [12.5], (10.0, 1000.0))
    assert len(calls) == 21


def test_order_frame_on_demand_is_the_live_order_track():
    items = _stream(4.0, accel=0.0)
    live = Comparator(ComparatorConfig(order_tracks=True))
    live.on_prediction(sample_prediction())
    tracks = 0
    for item in items:
        if isinstance(item, SpeedSample):
            live.on_speed(item)
            continue
        out = live.on_vibration(item)
        with_speed = [f for f in out.spectra if live.order_frame(f, FS) is not None]
        assert len(with_speed) == len(out.orders)
        for frame, track in zip(with_speed, out.orders):
            again = live.order_frame(frame, FS)
            assert (again.stamp_ns, again.speed_rpm) == (track.stamp_ns, track.speed_rpm)
            np.testing.assert_array_equal(again.amplitude, track.amplitude)
            np.testing.assert_array_equal(again.phase_deg, track.phase_deg)
            tracks += 1
    assert tracks > 10
    # The 1x of channel 0 (amplitude 1 m/s^2) against the closed form.
    one = int(np.argmin(np.abs(out.orders[-1].orders - 1.0)))
    assert out.orders[-1].amplitude[one, 0] == pytest.approx(1.0, rel=0.02)
    idle = Comparator()
    idle.on_prediction(sample_prediction())
    blocks = [i for i in items if isinstance(i, VibrationBlock)]
    frames = [f for b in blocks for f in idle.on_vibration(b).spectra]
    assert frames and all(idle.order_frame(f, FS) is None for f in frames)  # no speed


def test_replay_dashboard_gets_the_live_order_tracks_of_what_it_shows(monkeypatch, tmp_path):
    items = _stream(12.0)
    prediction = sample_prediction()
    settings = ReplaySettings(progress=False, rerun_path=str(tmp_path / 'replay.rrd'))
    computed = []
    real = comparator_module.order_amplitudes
    monkeypatch.setattr(comparator_module, 'order_amplitudes',
                        lambda *a, **k: computed.append(1) or real(*a, **k))
    replay = AlarmReplay(prediction, settings)
    shown = []
    log_now = replay._dashboard.view.log_now

    def capture(record):
        if isinstance(record, ComparatorOutput):
            shown.append(record)
        log_now(record)

    replay._dashboard.view.log_now = capture
    live = Comparator(replace(settings.comparator, order_tracks=True))
    live.on_prediction(prediction)
    expected = {}
    live_tracks = 0
    for item in items:
        replay.on_time(item.stamp_ns)
        if isinstance(item, SpeedSample):
            replay.on_speed(item)
            live.on_speed(item)
        else:
            out = live.on_vibration(item)
            live_tracks += len(out.orders)
            if out.orders:
                expected[out.spectra[-1].stamp_ns] = out.orders[-1]
            replay.on_vibration(item)
    replay.close()
    with_spectra = [o for o in shown if o.spectra]
    assert 3 <= len(with_spectra) < len(expected)  # the dashboard shows every ~2 s
    for out in with_spectra:
        assert len(out.orders) == 1
        track, want = out.orders[0], expected[out.spectra[-1].stamp_ns]
        assert (track.stamp_ns, track.speed_rpm) == (want.stamp_ns, want.speed_rpm)
        np.testing.assert_array_equal(track.amplitude, want.amplitude)
        np.testing.assert_array_equal(track.phase_deg, want.phase_deg)
    # Only the shown segments' order tracks were computed (the live core: every segment).
    assert live_tracks > 2 * len(with_spectra)
    assert len(computed) - live_tracks == len(with_spectra)
    assert (tmp_path / 'replay.rrd').stat().st_size > 0


def test_cascade_sums_are_the_mean_spectra_per_speed_bin():
    cascade = Cascade.over(6000.0, 6, 500.0)
    freqs = np.fft.rfftfreq(256, 1 / 2000.0)
    rng = np.random.default_rng(5)
    frames = []
    for rpm in (500.0, 600.0, 2500.0):
        amplitude = rng.random((2, freqs.size))  # channel-major, as StreamingSpectrum gives
        frame = SpectrumFrame(0, 0, freqs, amplitude.T, amplitude.T, np.zeros((256, 2)))
        cascade.add(frame, rpm, ('a', 'b'))
        frames.append(amplitude.T[freqs <= 500.0])
    assert cascade.amplitude_sum.shape == (6, int((freqs <= 500.0).sum()), 2)
    assert cascade.count.tolist() == [2, 0, 1, 0, 0, 0]
    np.testing.assert_allclose(cascade.amplitude_sum[0], frames[0] + frames[1], rtol=1e-15)
    np.testing.assert_allclose(cascade.amplitude_sum[2], frames[2], rtol=1e-15)
    assert not cascade.amplitude_sum[1].any()
