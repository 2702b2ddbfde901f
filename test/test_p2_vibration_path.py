"""
The vibration path's cheaper steps (issue 15, section 4): the numbers of the steps they replace.

Each cheaper step is checked against the numpy or scipy computation it stands
for, written out here as the reference, on inputs made to hit its edges: the
model-drift prefilter (peaks at order lines, zero or negative, modes out of
band) against the numpy masks and log ratios; pick_peaks with bands at and
beyond the grid's ends, and each row of a batch of spectra searched at once,
against scipy.signal.find_peaks with the in-band mask;
one time's shaft speed against np.interp over the whole record (stamps that
round to the same float, non-finite speeds); the cascade's peak counts
against np.add.at; the streaming spectra in any block sizes against the
windowed FFT of each segment of the whole record; a block whose channels are
not the replay's columns kept in its columns.
"""
import math

from helpers import find_peaks_reference, sample_prediction
from hypothesis import example, given
from hypothesis import strategies as st
import numpy as np
import pytest
from rotor_model.units import NS
from rotor_monitor.alarms import ModelDriftConfig, ModelDriftMonitor
import rotor_monitor.alarms.model_drift as model_drift
from rotor_monitor.analysis.dsp import (
    channel_spectra,
    pick_peaks,
    pick_peaks_each,
    SpectrumConfig,
    StreamingSpectrum,
)
from rotor_monitor.analysis.shaft_angle import ShaftAngle
from rotor_monitor.offline.alarm_replay import AlarmReplay
from rotor_monitor.offline.series import Cascade
from rotor_monitor.offline.settings import ReplaySettings
from rotor_monitor.records import ModesAtSpeed, SpeedSample, VibrationBlock

START = 1_767_225_600 * NS
FS = 10_000.0

finite = st.floats(-2000.0, 2000.0, allow_nan=False).map(lambda x: round(x, 3))


def _reference_kept(peaks_hz, order_hz, exclusion_pct):
    """Return the drift monitor's peaks as its numpy masks had them: off the lines, > 0 Hz."""
    peaks = np.asarray(peaks_hz, dtype=np.float64)
    if peaks.size and np.size(order_hz):
        with np.errstate(divide='ignore', invalid='ignore'):
            near = np.abs(peaks[:, None] / np.asarray(order_hz)[None, :] - 1.0)
        peaks = peaks[~np.any(near * 100.0 <= exclusion_pct, axis=1)]
    return peaks[peaks > 0]


def _reference_may_pair(peaks, predicted_hz, band_hz, search_pct):
    """Return whether a peak lies within search_pct of a positive in-band mode (numpy logs)."""
    predicted = np.asarray(predicted_hz, dtype=np.float64)
    predicted = predicted[predicted > 0]
    predicted = predicted[(predicted >= band_hz[0]) & (predicted <= band_hz[1])]
    if not peaks.size or not predicted.size:
        return False
    ratio = np.abs(np.log(predicted[None, :] / peaks[:, None]))
    return bool(np.any(ratio <= math.log1p(search_pct / 100.0)))


@given(peaks=st.lists(finite, max_size=8),
       orders=st.lists(st.sampled_from([0.0, 12.5, 25.0, 50.0, 100.0]), max_size=4),
       near_order=st.lists(st.floats(-0.03, 0.03), max_size=3),
       modes=st.lists(st.floats(-50.0, 1500.0, allow_nan=False), min_size=1, max_size=6),
       near_mode=st.lists(st.floats(-0.3, 0.3), max_size=3))
def test_drift_pairs_the_peaks_the_numpy_masks_kept(peaks, orders, near_order, modes,
                                                    near_mode):
    # Peaks put close to an order line (around the exclusion) and to a mode (around search_pct).
    peaks = peaks + [o * (1 + d) for o, d in zip(orders, near_order)] + \
        [m * (1 + d) for m, d in zip(modes, near_mode)]
    band = (10.0, 1000.0)
    config = ModelDriftConfig()
    asked = []
    real_pair = model_drift.pair
    n = len(modes)
    at_speed = ModesAtSpeed(speed_rpm=3000.0, mode_index=np.arange(n),
                            frequency_hz=np.array(modes), damping_ratio=np.full(n, 0.02),
                            family=('lateral',) * n, whirl=('forward',) * n)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(model_drift, 'pair',
                      lambda *a, **k: asked.append(np.array(a[0])) or real_pair(*a, **k))
        ModelDriftMonitor(config).update(START, peaks, at_speed, orders, band)
    kept = _reference_kept(peaks, orders, config.order_exclusion_pct)
    positive = np.array([m for m in modes if m > 0])
    # Only a peak within a hair (1e-8 of the log limit) of search_pct may be judged apart.
    edge = kept.size and positive.size and np.any(np.isclose(
        np.abs(np.log(positive[None, :] / kept[:, None])),
        math.log1p(config.search_pct / 100.0), rtol=1e-8, atol=0))
    if not edge:
        assert bool(asked) == _reference_may_pair(kept, modes, band, config.search_pct)
    for peaks_asked in asked:
        np.testing.assert_array_equal(peaks_asked, kept)


@given(seed=st.integers(0, 2 ** 32 - 1), nperseg=st.sampled_from([16, 64, 256]),
       lo_bin=st.integers(0, 40), hi_bin=st.integers(1, 200), on_bin=st.booleans(),
       quantum=st.sampled_from([0.0, 0.5]), count=st.integers(0, 10))
def test_peaks_at_the_grid_ends_are_find_peaks_peaks(seed, nperseg, lo_bin, hi_bin, on_bin,
                                                     quantum, count):
    rng = np.random.default_rng(seed)
    freqs = np.fft.rfftfreq(nperseg, 1 / FS)
    df = freqs[1]
    spectrum = rng.gamma(2.0, 1.0, freqs.size) * (1 + 30 * (rng.random(freqs.size) < 0.1))
    if quantum:
        spectrum = np.round(spectrum / quantum) * quantum  # plateaus and zeros
    # Band edges on the bins (a bin on an edge counts) or between them, up to beyond the grid.
    lo = float(freqs[min(lo_bin, freqs.size - 1)]) + (0.0 if on_bin else 0.4 * df)
    hi = float(freqs[hi_bin]) if on_bin and hi_bin < freqs.size else lo + (hi_bin + 0.6) * df
    band = (lo, hi)
    found, values = pick_peaks(freqs, spectrum, count, 3.0, band)
    reference = find_peaks_reference(freqs, spectrum, count, 3.0, band)
    np.testing.assert_array_equal(found, reference[0])
    np.testing.assert_array_equal(values, reference[1])
    assert found.dtype == np.float64 and values.dtype == spectrum.dtype


@given(seed=st.integers(0, 2 ** 32 - 1), rows=st.integers(1, 5),
       plateau_row=st.integers(-1, 4), spike=st.booleans())
def test_each_row_of_a_batch_is_find_peaks_peaks(seed, rows, plateau_row, spike):
    rng = np.random.default_rng(seed)
    freqs = np.fft.rfftfreq(256, 1 / FS)
    spectra = rng.gamma(2.0, 1.0, (rows, freqs.size))
    if 0 <= plateau_row < rows:  # one row with plateaus: the search goes row by row
        spectra[plateau_row] = np.round(spectra[plateau_row])
    if spike:  # the strongest peak at a row's last in-band bin, next to the next row
        spectra[:, 39] = 1e6
    band = (float(freqs[2]), float(freqs[39]))
    picked = pick_peaks_each(freqs, spectra, 6, 3.0, band)
    assert len(picked) == rows
    for row, (found, values) in zip(spectra, picked):
        reference = find_peaks_reference(freqs, row, 6, 3.0, band)
        np.testing.assert_array_equal(found, reference[0])
        np.testing.assert_array_equal(values, reference[1])


@given(gaps=st.lists(st.integers(1, 40_000_000), min_size=1, max_size=30),
       speeds=st.lists(st.floats(-500.0, 1000.0, allow_nan=False) | st.just(math.inf),
                       min_size=31, max_size=31),
       offsets=st.lists(st.integers(-50_000_000, 1_300_000_000), min_size=1, max_size=20))
@example(gaps=[1, 1, 1, 1], speeds=[0.0] * 4 + [1.0] + [0.0] * 26, offsets=[0])  # 5 in 4 ns
def test_speed_at_one_time_is_np_interp_over_the_record(gaps, speeds, offsets):
    # Stamps ~1.8e18 ns: a float64 holds them to 256 ns, so close samples compare equal in float.
    record = ShaftAngle(max_gap_s=1.0, capacity=64)
    stamps = START + np.cumsum([0] + gaps)
    for stamp, omega in zip(stamps.tolist(), speeds):
        record.append(stamp, omega)
    t = record.t[:record.size]
    omega = record.omega[:record.size]
    times = [int(t[0]) + k for k in offsets] + [int(s) for s in t] + [int(s) + 100 for s in t]
    for stamp in times:
        expected = np.interp(float(stamp), t.astype(np.float64), omega)
        got = record.omega_at(np.asarray(stamp))
        assert got == expected or (math.isnan(got) and math.isnan(expected))


@given(rpms=st.lists(st.floats(-100.0, 7000.0, allow_nan=False) | st.just(math.nan),
                     min_size=1, max_size=20),
       freqs=st.lists(st.lists(st.floats(-50.0, 900.0, allow_nan=False) | st.just(math.nan),
                               max_size=8), min_size=20, max_size=20))
def test_cascade_peak_counts_are_add_at_counts(rpms, freqs):
    cascade = Cascade.over(6000.0, 30, 800.0)
    reference = np.zeros_like(cascade.peaks)
    for rpm, peaks in zip(rpms, freqs):
        cascade.add_peaks(rpm, np.array(peaks))
        i = int(np.searchsorted(cascade.edges_rpm, rpm, side='right')) - 1
        if 0 <= i < cascade.edges_rpm.size - 1 and peaks:
            j = np.searchsorted(cascade.peak_edges_hz, peaks, side='right') - 1
            np.add.at(reference[i], j[(j >= 0) & (j < cascade.peak_edges_hz.size - 1)], 1)
    np.testing.assert_array_equal(cascade.peaks, reference)


@given(sizes=st.lists(st.integers(0, 300), min_size=1, max_size=12),
       overlap=st.sampled_from([0.0, 0.5, 0.75]), averages=st.integers(1, 3),
       seed=st.integers(0, 1000))
def test_spectra_in_any_blocks_are_the_segments_of_the_record(sizes, overlap, averages, seed):
    config = SpectrumConfig(nperseg=64, overlap=overlap, averages=averages, band_hz=(0.0, 5e3))
    rng = np.random.default_rng(seed)
    record = rng.normal(0.0, 1.0, (sum(sizes), 3)).astype(np.float32)
    stream = StreamingSpectrum(config, FS, 3)
    frames, start = [], 0
    for size in sizes:
        frames += stream.feed(record[start:start + size], START + int(round(start * NS / FS)))
        start += size
    hop = config.hop
    starts = range(0, record.shape[0] - config.nperseg + 1, hop)
    assert len(frames) == len(starts)
    psds = []
    for frame, first in zip(frames, starts):
        segment = record[first:first + config.nperseg].astype(np.float64)
        _, amplitude, psd = channel_spectra(segment.T, FS, config.window)
        psds.append(psd)
        np.testing.assert_array_equal(frame.segment, segment)
        np.testing.assert_array_equal(frame.amplitude, amplitude.T)
        np.testing.assert_allclose(frame.psd, np.mean(psds[-averages:], axis=0).T,
                                   rtol=1e-12, atol=0)
        assert frame.start_ns == START + int(round(first * NS / FS))
        assert not frame.segment.flags.writeable


def test_a_block_not_in_the_columns_keeps_its_levels_in_their_columns():
    replay = AlarmReplay(sample_prediction(), ReplaySettings(progress=False))
    rng = np.random.default_rng(0)
    for k in range(60):
        stamp = START + k * NS // 100
        replay.on_time(stamp)
        replay.on_speed(SpeedSample(stamp, ('xhd',), np.array([150.0]), None))
    for k, channels in enumerate([('a', 'b')] * 3 + [('b', 'c')] * 3 + [('a', 'b')] * 2):
        block = VibrationBlock(START + k * 4096 * NS // 10_000, FS, channels,
                               rng.normal(0.0, 1.0, (4096, 2)).astype(np.float32))
        replay.on_time(block.stamp_ns)
        replay.on_vibration(block)
    assert replay.channels == ('a', 'b', 'c')
    t, values = replay.overall.rows()
    assert values.shape[1] == 3 and t.size > 6
    seen = np.isfinite(values)
    # Rows of ('a', 'b') blocks have no 'c'; rows of ('b', 'c') blocks (a fresh analyser:
    # their first frames come a segment later) no 'a'; 'b' has a level in every row.
    assert seen[:, 1].all()
    assert not (seen[:, 0] & seen[:, 2]).any()
    assert seen[:, 0].any() and seen[:, 2].any()
    assert (values[seen] > 0).all()  # RMS velocity of noise, mm/s
