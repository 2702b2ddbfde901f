"""DSP against closed forms: sine amplitudes, RMS by integration, Welch, order tracking, peaks."""
import math

import numpy as np
import pytest
from rotor_monitor.analysis.dsp import (
    band_weights,
    channel_spectra,
    order_amplitudes,
    pick_peaks,
    segment_spectra,
    SpectrumConfig,
    StreamingSpectrum,
    welch_psd,
)
from scipy import signal

FS = 25600.0


def band_rms(freqs_hz, psd, band_hz, quantity='acceleration'):
    """RMS acceleration (m/s^2) or velocity (m/s) per channel through band_weights."""
    return np.sqrt(band_weights(freqs_hz, band_hz) @ psd)[0 if quantity == 'acceleration' else 1]


def test_sine_amplitude_and_rms_levels():
    """A bin-centred sine reads its amplitude; band RMS of acc. and velocity match A/sqrt(2)."""
    n = 8192
    f0 = 100 * FS / n  # 312.5 Hz, on a bin
    t = np.arange(4 * n) / FS
    amp = 3.0
    x = (amp * np.sin(2 * np.pi * f0 * t))[:, None]
    freqs, a, _ = segment_spectra(x[:n], FS, 'hann')
    assert freqs[np.argmax(a[:, 0])] == pytest.approx(f0)
    assert a[:, 0].max() == pytest.approx(amp, rel=1e-6)
    f, psd = welch_psd(x, FS, SpectrumConfig(nperseg=n))
    acc = band_rms(f, psd, (10.0, 1000.0), 'acceleration')[0]
    vel = band_rms(f, psd, (10.0, 1000.0), 'velocity')[0]
    assert acc == pytest.approx(amp / math.sqrt(2), rel=1e-3)
    assert vel == pytest.approx(amp / (2 * np.pi * f0) / math.sqrt(2), rel=1e-3)
    # Off-bin: the PSD integral keeps the power even though the peak scallops.
    x2 = (amp * np.sin(2 * np.pi * 317.3 * t))[:, None]
    f, psd = welch_psd(x2, FS, SpectrumConfig(nperseg=n))
    assert band_rms(f, psd, (10.0, 1000.0))[0] == pytest.approx(amp / math.sqrt(2), rel=5e-3)
    assert band_rms(f, psd, (400.0, 1000.0))[0] < 0.05 * amp


def test_white_noise_band_rms_and_welch_agreement():
    """Streaming PSD average equals scipy.signal.welch; white-noise RMS = sigma*sqrt(B/Nyq)."""
    rng = np.random.default_rng(3)
    sigma = 2.0
    cfg = SpectrumConfig(nperseg=2048, overlap=0.5, averages=15)
    x = sigma * rng.standard_normal((2048 * 8, 2))
    f_ref, psd_ref = signal.welch(x, FS, window='hann', nperseg=2048, noverlap=1024, axis=0,
                                  detrend=False)
    frames = StreamingSpectrum(cfg, FS, 2).feed(x, 0)
    assert len(frames) == 15
    np.testing.assert_allclose(frames[-1].psd, psd_ref, rtol=1e-9, atol=1e-20)
    f, psd = welch_psd(x, FS, cfg)
    np.testing.assert_allclose(psd, psd_ref, rtol=1e-9)
    rms = band_rms(f_ref, psd_ref, (1000.0, 5000.0))
    np.testing.assert_allclose(rms, sigma * math.sqrt(4000.0 / (FS / 2)), rtol=0.05)


def test_streaming_is_independent_of_block_size():
    """Blocks of any size give the same segments and stamps as one long block."""
    rng = np.random.default_rng(5)
    x = rng.standard_normal((20000, 3)).astype(np.float32)
    cfg = SpectrumConfig(nperseg=1024, overlap=0.75, averages=4)
    ref = StreamingSpectrum(cfg, FS, 3).feed(x, 1_000_000_000)
    stream = StreamingSpectrum(cfg, FS, 3)
    got, start = [], 0
    for size in (1, 700, 333, 4096, 5000, 9870):
        got += stream.feed(x[start:start + size], 1_000_000_000 + round(start * 1e9 / FS))
        start += size
    assert start == 20000 and len(got) == len(ref) == 1 + (20000 - 1024) // 256
    for a, b in zip(got, ref):
        assert abs(a.stamp_ns - b.stamp_ns) <= 1
        np.testing.assert_allclose(a.psd, b.psd, rtol=1e-6)
    assert ref[0].stamp_ns == 1_000_000_000 + round(512 * 1e9 / FS)


def test_order_tracking_on_a_run_up():
    """Computed order tracking recovers 1x and 2x amplitude and phase during a speed ramp."""
    n = 8192
    t = np.arange(n) / FS
    omega0, alpha = 2 * np.pi * 40.0, 2 * np.pi * 30.0  # 40 Hz + 30 Hz/s: smears an FFT line
    theta = omega0 * t + 0.5 * alpha * t ** 2
    x = np.column_stack([
        2.0 * np.cos(theta + 0.3) + 0.5 * np.cos(2 * theta - 1.2),
        0.7 * np.cos(theta - 2.0)])
    c = order_amplitudes(x, FS, theta, [1.0, 2.0, 3.0], 'hann')
    np.testing.assert_allclose(np.abs(c[:2, 0]), [2.0, 0.5], rtol=0.01)
    np.testing.assert_allclose(np.angle(c[:2, 0]), [0.3, -1.2], atol=0.01)
    assert abs(c[0, 1]) == pytest.approx(0.7, rel=0.01)
    assert np.angle(c[0, 1]) == pytest.approx(-2.0, abs=0.01)
    assert np.all(np.abs(c[2]) < 0.01)
    _, a, _ = segment_spectra(x, FS, 'hann')
    assert a[:, 0].max() < 0.9 * 2.0  # the plain spectrum smears the 1x line over the sweep


def test_peak_picking_interpolates_below_a_bin():
    """Two sines in noise give two peaks at their frequencies within a tenth of a bin."""
    rng = np.random.default_rng(7)
    n = 4096
    t = np.arange(n) / FS
    x = np.sin(2 * np.pi * 123.4 * t) + 0.3 * np.sin(2 * np.pi * 456.7 * t)
    x = (x + 0.01 * rng.standard_normal(n))[:, None]
    freqs, a, _ = segment_spectra(x, FS, 'hann')
    f, v = pick_peaks(freqs, a[:, 0], count=2, prominence_db=10, band_hz=(10, 1000))
    df = FS / n
    assert np.all(np.abs(np.sort(f) - [123.4, 456.7]) < 0.1 * df)
    assert v[0] > v[1]
    # Only the band counts: the stronger 123.4 Hz line is outside 200-1000 Hz.
    f, _ = pick_peaks(freqs, a[:, 0], count=1, prominence_db=10, band_hz=(200, 1000))
    assert f.size == 1 and abs(f[0] - 456.7) < 0.1 * df


def test_band_weights_give_channel_spectra_levels():
    """Channel-major spectra equal the sample-major ones; weights integrate the PSD band."""
    rng = np.random.default_rng(11)
    x = rng.standard_normal((3, 2048, 2))
    freqs, amp, psd = segment_spectra(x, FS, 'hann')
    freqs_cm, amp_cm, psd_cm = channel_spectra(np.swapaxes(x, 1, 2), FS, 'hann')
    np.testing.assert_allclose(np.swapaxes(psd_cm, 1, 2), psd, rtol=1e-12)
    np.testing.assert_allclose(np.swapaxes(amp_cm, 1, 2), amp, rtol=1e-12)
    weights = band_weights(freqs, (100.0, 2000.0))
    keep = (freqs >= 100.0) & (freqs <= 2000.0)
    df = freqs[1] - freqs[0]
    expected_acc = np.sqrt(psd[0][keep].sum(axis=0) * df)
    expected_vel = np.sqrt((psd[0][keep] / ((2 * np.pi * freqs[keep]) ** 2)[:, None]).sum(
        axis=0) * df)
    acc, vel = np.sqrt(weights @ psd[0])
    np.testing.assert_allclose(acc, expected_acc, rtol=1e-12)
    np.testing.assert_allclose(vel, expected_vel, rtol=1e-12)


def test_config_rejects_bad_settings():
    """Bad spectrum settings name the field and what is allowed."""
    with pytest.raises(ValueError, match=r'overlap=1.0, must be in \[0, 1\)'):
        SpectrumConfig(overlap=1.0)
    with pytest.raises(ValueError, match="window='nope'"):
        SpectrumConfig(window='nope')
    with pytest.raises(ValueError, match='band_hz'):
        SpectrumConfig(band_hz=(100.0, 10.0))
