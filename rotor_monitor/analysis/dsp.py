"""
Vibration signal processing on sample arrays (pure numpy/scipy, no ROS).

Conventions: samples are acceleration in m/s^2 with shape (n_samples,
n_channels); spectra have shape (n_freq, n_channels) on the one-sided
frequency grid ``np.fft.rfftfreq(nperseg, 1 / fs)``. ``psd`` is the power
spectral density in (m/s^2)^2/Hz (window power corrected, so band integrals
give RMS values); ``amplitude`` the peak amplitude spectrum in m/s^2
(window coherent-gain corrected, so a sine of amplitude A reads A).

Overall levels follow ISO 20816: RMS acceleration and RMS velocity in a
band (default 10-1000 Hz), velocity by frequency-domain integration
(PSD_v = PSD_a / (2 pi f)^2). Order tracking is computed (not resampled):
each order's complex amplitude is the windowed projection of the segment on
exp(j * order * theta(t)), theta the shaft angle of the reference shaft.
"""
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
import functools
import math

import numpy as np
from rotor_model.errors import ConfigError
from scipy import fft, signal

TINY = np.finfo(np.float64).tiny


@dataclass(frozen=True)
class SpectrumConfig:
    """
    Spectral analysis settings.

    ``nperseg`` samples per FFT segment; ``overlap`` fraction of a segment
    shared with the next (0 <= overlap < 1); ``window`` a scipy.signal window
    name; ``averages`` number of segments in the linear PSD average;
    ``band_hz`` (low, high) band of the overall levels in Hz.
    """

    nperseg: int = 4096
    overlap: float = 0.5
    window: str = 'hann'
    averages: int = 4
    band_hz: tuple[float, float] = (10.0, 1000.0)

    def __post_init__(self) -> None:
        """Reject settings that cannot give a spectrum, naming the field."""
        if int(self.nperseg) < 16:
            raise ConfigError(f'nperseg={self.nperseg}, must be >= 16 samples')
        if not 0.0 <= float(self.overlap) < 1.0:
            raise ConfigError(f'overlap={self.overlap}, must be in [0, 1)')
        if int(self.averages) < 1:
            raise ConfigError(f'averages={self.averages}, must be >= 1')
        lo, hi = self.band_hz
        if not 0.0 <= lo < hi:
            raise ConfigError(f'band_hz={self.band_hz}, must be 0 <= low < high (Hz)')
        try:
            signal.get_window(self.window, 16)
        except ValueError as exc:
            raise ConfigError(
                f'window={self.window!r} is not a scipy.signal window: {exc}') from None

    @property
    def hop(self) -> int:
        """Return the samples between the starts of consecutive segments."""
        return max(1, int(round(self.nperseg * (1.0 - self.overlap))))


@functools.lru_cache(maxsize=32)
def window_weights(window: str, nperseg: int) -> tuple[np.ndarray, float, float]:
    """
    Return (w (nperseg,), coherent gain sum(w), power sum(w^2)) of a periodic window.

    Cached (scipy builds a window in about 0.1 ms, every segment needs one);
    ``w`` is read-only, shared by every caller.
    """
    w = signal.get_window(window, nperseg, fftbins=True).astype(np.float64)
    w.setflags(write=False)
    return w, float(w.sum()), float(np.dot(w, w))


def segment_spectra(segments: np.ndarray, fs: float,
                    window: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (freqs_hz, amplitude, psd) of windowed segments.

    ``segments`` (..., nperseg, n_channels) m/s^2; ``amplitude`` peak m/s^2
    and ``psd`` (m/s^2)^2/Hz, both (..., n_freq, n_channels).
    """
    freqs, amplitude, psd = channel_spectra(np.swapaxes(segments, -1, -2), fs, window)
    return freqs, np.swapaxes(amplitude, -1, -2), np.swapaxes(psd, -1, -2)


def channel_spectra(segments: np.ndarray, fs: float,
                    window: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (freqs_hz, amplitude, psd) of windowed channel-major segments.

    As :func:`segment_spectra` with the channel axis first: ``segments``
    (..., n_channels, nperseg); ``amplitude`` and ``psd`` (..., n_channels,
    n_freq), C-contiguous. The FFT runs along contiguous memory (a strided
    FFT axis costs almost twice as much).
    """
    nperseg = segments.shape[-1]
    w = window_weights(window, nperseg)[0]
    freqs, psd_scale, amplitude_scale = _spectrum_scales(window, nperseg, float(fs))
    # Windowed straight into a new C-ordered array (one pass), transformed in place.
    windowed = np.multiply(segments, w, order='C', dtype=np.float64)
    spec = fft.rfft(windowed, axis=-1, overwrite_x=True)
    mag2 = np.square(spec.real)
    mag2 += np.square(spec.imag)
    psd = mag2 * psd_scale
    amplitude = np.sqrt(mag2, out=mag2)
    amplitude *= amplitude_scale
    return freqs, amplitude, psd


@functools.lru_cache(maxsize=32)
def _spectrum_scales(window: str, nperseg: int,
                     fs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (freqs_hz, psd scale, amplitude scale) (n_freq,) each of :func:`channel_spectra`.

    |X|^2 times the psd scale is the one-sided PSD ((m/s^2)^2/Hz); |X|
    times the amplitude scale the peak amplitude (m/s^2). Cached per grid
    (the same for every segment of a stream), read-only.
    """
    _, coherent, power = window_weights(window, nperseg)
    one_sided = np.full(nperseg // 2 + 1, 2.0)
    one_sided[0] = 1.0
    if nperseg % 2 == 0:
        one_sided[-1] = 1.0
    out = (np.fft.rfftfreq(nperseg, 1.0 / fs), one_sided / (fs * power), one_sided / coherent)
    for a in out:
        a.setflags(write=False)
    return out


def welch_psd(samples: np.ndarray, fs: float,
              config: SpectrumConfig = SpectrumConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Return (freqs_hz, psd (n_freq, n_channels)) by Welch's method over a whole record."""
    nperseg = min(int(config.nperseg), samples.shape[0])
    return signal.welch(samples, fs=fs, window=config.window, nperseg=nperseg,
                        noverlap=nperseg - min(config.hop, nperseg), axis=0,
                        scaling='density', detrend=False)


def band_weights(freqs_hz: np.ndarray | Sequence[float],
                 band_hz: tuple[float, float]) -> np.ndarray:
    """
    Return the weights (2, n_freq) of the overall levels in ``band_hz`` (low, high) Hz.

    For a PSD ``psd`` (n_freq, n_channels) in (m/s^2)^2/Hz on the grid
    ``freqs_hz`` (n_freq,), ``np.sqrt(weights @ psd)`` is (2, n_channels):
    row 0 the RMS acceleration (m/s^2), row 1 the RMS velocity (m/s, once
    integrated in the frequency domain). DC is never included. One
    weighted sum per row, so a caller that keeps the weights pays one
    matrix product per spectrum.
    """
    freqs_hz = np.asarray(freqs_hz, dtype=np.float64)
    lo, hi = band_hz
    keep = (freqs_hz >= lo) & (freqs_hz <= hi) & (freqs_hz > 0)
    df = freqs_hz[1] - freqs_hz[0]
    weights = np.zeros((2, freqs_hz.size))
    weights[0, keep] = df
    weights[1, keep] = df / (2 * np.pi * freqs_hz[keep]) ** 2
    return weights


def order_amplitudes(segment: np.ndarray, fs: float, theta: np.ndarray,
                     orders: np.ndarray | Sequence[float], window: str) -> np.ndarray:
    """
    Return the complex order amplitudes (n_orders, n_channels) of one segment.

    ``segment`` (nperseg, n_channels) m/s^2; ``theta`` (nperseg,) reference
    shaft angle in rad at each sample; ``orders`` (n_orders,) multiples of
    the reference speed. Modulus = peak acceleration (m/s^2) of that order,
    argument = phase (rad) against the shaft angle (the order's cosine peaks
    at theta = -phase / order).
    """
    w, coherent, _ = window_weights(window, segment.shape[0])
    phasors = order_phasors(np.asarray(orders, dtype=np.float64), np.asarray(theta))
    # Real BLAS products on a contiguous copy: a strided or mixed complex @ real
    # product falls off BLAS and is two orders of magnitude slower.
    data = np.ascontiguousarray(segment, dtype=np.float64)
    re = (phasors.real * w) @ data
    im = (phasors.imag * w) @ data
    return (2.0 / coherent) * (re - 1j * im)


def order_phasors(orders: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """
    Return exp(j * order * theta) (n_orders, n) for ``orders`` (n_orders,) and ``theta`` (n,) rad.

    Whole and half orders (the engine orders of a four-stroke) are powers of
    exp(j * theta / 2): one complex exponential and a few products instead of
    one exponential per order, which dominates the order tracking cost.
    """
    halves = np.rint(2.0 * orders)
    top = int(halves.max()) if orders.size else 0
    if not orders.size or np.any(np.abs(2.0 * orders - halves) > 1e-9) or \
            np.any(halves < 1) or top > 4 * orders.size:
        return np.exp(1j * np.outer(orders, theta))
    out = np.empty((orders.size, theta.size), np.complex128)
    base = np.exp(0.5j * theta)
    power = base
    rows = halves.astype(np.intp).tolist()
    for k in range(1, top + 1):
        if k > 1:
            power = power * base
        # Row by row: a boolean-mask assignment of one row costs ten times a row copy.
        for i, half in enumerate(rows):
            if half == k:
                out[i] = power
    return out


def pick_peaks(freqs_hz: np.ndarray, spectrum: np.ndarray, count: int = 8,
               prominence_db: float = 6.0, band_hz: tuple[float, float] = (0.0, math.inf),
               ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (freq_hz (k,), value (k,)) of the ``count`` most prominent peaks, strongest first.

    ``spectrum`` (n_freq,) a PSD or amplitude spectrum on the increasing grid
    ``freqs_hz``; only peaks in ``band_hz`` count, with their prominence (dB
    of 10*log10(spectrum)) measured within the band and one bin either side;
    peak frequencies refined by parabolic interpolation of the log spectrum
    (accurate to a small fraction of a bin).
    """
    return pick_peaks_each(freqs_hz, spectrum[None, :], count, prominence_db, band_hz)[0]


def pick_peaks_each(freqs_hz: np.ndarray, spectra: np.ndarray, count: int = 8,
                    prominence_db: float = 6.0,
                    band_hz: tuple[float, float] = (0.0, math.inf),
                    ) -> list[tuple[np.ndarray, np.ndarray]]:
    """
    Return :func:`pick_peaks` of each row of ``spectra`` (m, n_freq): m (freq_hz, value) pairs.

    The rows are searched in one pass (a spectrum's search costs per call
    more than per bin): their log levels laid end to end, each followed by
    a NaN, which is no peak nor higher or lower than a peak's neighbour,
    and where scipy's search for a peak's bases stops.
    """
    if not spectra.shape[0]:
        return []
    lo, hi = band_hz
    # The band [inside, beyond) only, one bin either side: what lies beyond it is not
    # watched, and the search costs per bin.
    inside = int(freqs_hz.searchsorted(lo, side='left'))
    beyond = int(freqs_hz.searchsorted(hi, side='right'))
    first = max(inside - 1, 0)
    last = max(min(beyond + 1, spectra.shape[1]), first)  # a band upside down: nothing
    rows, width = spectra.shape[0], last - first + 1
    line = np.empty((rows, width))
    line[:, -1] = np.nan
    level = line[:, :-1]
    np.maximum(spectra[:, first:last], TINY, out=level)
    np.log10(level, out=level)
    level *= 10.0
    idx, prominence = _prominent_peaks(line.reshape(-1), prominence_db, width)
    ends = np.searchsorted(idx, np.arange(1, rows + 1) * width).tolist()
    freqs, df = freqs_hz[first:last], float(freqs_hz[1] - freqs_hz[0])
    picked = []
    for row, (start, end) in enumerate(zip([0] + ends, ends)):
        # A peak lies between its two neighbours, so within [inside, beyond): lo <= f <= hi.
        top = idx[start:end][np.argsort(prominence[start:end])[::-1][:count]] - row * width
        found = []
        for i in top.tolist():  # a few peaks: Python floats cost less than numpy calls
            left, mid, right = level[row, i - 1:i + 2].tolist()
            denom = left - 2 * mid + right
            shift = 0.5 * (left - right) / denom if denom < 0 else 0.0
            found.append(float(freqs[i]) + shift * df)
        picked.append((np.array(found, dtype=np.float64), spectra[row, first:last][top]))
    return picked


def _prominent_peaks(line: np.ndarray, prominence: float,
                     width: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (index, prominence) of the peaks of ``line`` (m * width,) at least ``prominence`` high.

    ``line`` rows of ``width`` samples, each ending in NaN; per row as
    ``scipy.signal.find_peaks(row, prominence=prominence)``. Without plateaus
    (equal neighbours, which find_peaks resolves to their middle) a peak is a
    sample above both neighbours, found in one vectorised comparison instead
    of find_peaks' argument handling; with them, row by row.
    """
    if (line[1:] == line[:-1]).any():
        found = [signal.find_peaks(line[start:start + width - 1], prominence=prominence)
                 for start in range(0, line.size, width)]
        return (np.concatenate([idx + k * width for k, (idx, _) in enumerate(found)]),
                np.concatenate([props['prominences'] for _, props in found]))
    inner = line[1:-1]
    idx = np.flatnonzero((inner > line[:-2]) & (inner > line[2:])) + 1
    heights = signal.peak_prominences(line, idx)[0]
    keep = heights >= prominence
    return idx[keep], heights[keep]


@dataclass
class SpectrumFrame:
    """
    Result of one FFT segment of the streaming analysis.

    ``stamp_ns`` time of the segment centre; ``amplitude`` peak m/s^2 of this
    segment and ``psd`` the running average of the last ``averages``
    segments, both (n_freq, n_channels); ``segment`` the raw samples
    (nperseg, n_channels) for order tracking; ``start_ns`` first sample time.
    """

    stamp_ns: int
    start_ns: int
    freqs_hz: np.ndarray
    amplitude: np.ndarray
    psd: np.ndarray
    segment: np.ndarray


class StreamingSpectrum:
    """
    Overlapped, windowed FFT of a continuous multi-channel sample stream.

    Feed contiguous blocks with :meth:`feed`; every completed segment gives a
    SpectrumFrame. :meth:`reset` drops the buffered samples (after a gap).
    """

    def __init__(self, config: SpectrumConfig, sample_rate_hz: float, n_channels: int) -> None:
        """Set up for ``n_channels`` channels at ``sample_rate_hz`` Hz."""
        self.config = config
        self.fs = float(sample_rate_hz)
        self.n_channels = int(n_channels)
        self._history = deque(maxlen=int(config.averages))
        self.reset()

    def reset(self) -> None:
        """Forget buffered samples and the PSD average (the next block starts fresh)."""
        # Channel-major (n_channels, n): every per-channel operation runs on contiguous memory.
        self._pending = np.zeros((self.n_channels, 0), dtype=np.float64)
        self._history.clear()

    def feed(self, samples: np.ndarray, stamp_ns: int) -> list[SpectrumFrame]:
        """
        Append ``samples`` (n, n_channels) whose first sample is at ``stamp_ns``.

        Returns the list of SpectrumFrame completed by this block; their
        arrays are views of channel-major arrays (``frame.psd.T`` is
        C-contiguous).
        """
        # Anchor every segment to this block's stamp so rounding never accumulates.
        pending = self._pending.shape[1]
        data_ns = int(stamp_ns) - int(round(pending * 1e9 / self.fs))
        # The kept samples, then the block converted and turned channel-major in one pass.
        samples = np.asarray(samples)
        data = np.empty((self.n_channels, pending + samples.shape[0]))
        data[:, :pending] = self._pending
        data[:, pending:] = samples.T
        nperseg, hop = int(self.config.nperseg), self.config.hop
        n_seg = 0 if data.shape[1] < nperseg else 1 + (data.shape[1] - nperseg) // hop
        frames = []
        if n_seg:
            # (n_seg, n_channels, nperseg) view, segment k starting at sample k * hop, on the
            # C-ordered buffer (np.lib.stride_tricks.as_strided costs ten times more).
            step, channel_step = data.strides[1], data.strides[0]
            segments = np.ndarray((n_seg, self.n_channels, nperseg), np.float64, data,
                                  strides=(hop * step, channel_step, step))
            segments.flags.writeable = False
            freqs, amplitude, psd = channel_spectra(segments, self.fs, self.config.window)
            half_ns = int(round(nperseg * 0.5e9 / self.fs))
            for k in range(n_seg):
                self._history.append(psd[k])
                start_ns = data_ns + int(round(k * hop * 1e9 / self.fs))
                average = self._average()
                frames.append(SpectrumFrame(
                    stamp_ns=start_ns + half_ns, start_ns=start_ns, freqs_hz=freqs,
                    amplitude=amplitude[k].T, psd=average.T, segment=segments[k].T))
        self._pending = data[:, n_seg * hop:].copy()
        return frames

    def _average(self) -> np.ndarray:
        """Return the mean (n_channels, n_freq) of the kept PSDs, summed oldest first."""
        first, *rest = self._history
        total = first + rest[0] if rest else first.copy()
        for psd in rest[1:]:
            total += psd
        total /= len(self._history)
        return total
