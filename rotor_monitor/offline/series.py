"""
Bounded accumulators of a replay: memory that does not grow with the bag.

:class:`DecimatedSeries` a time history of at most ``capacity`` rows,
:class:`Intervals` merged time intervals with a total, :class:`Cascade`
spectra and spectral peaks binned by speed, :class:`Coverage` what the bag
held and what was missing. Times are int ns, speeds rpm.
"""
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
from rotor_monitor.analysis.dsp import SpectrumFrame

MAX_INTERVALS = 500
# Linear-frequency columns of the cascade's histogram of measured spectral peaks.
PEAK_BINS = 200


class DecimatedSeries:
    """
    A time history that keeps at most ``capacity`` rows whatever its length.

    Rows (t_ns, values (n,)) are appended; when full every other row is
    dropped and only every 2nd, 4th ... new row is kept.
    """

    def __init__(self, width: int, capacity: int = 4000):
        """Hold rows of ``width`` values (float64)."""
        self.t = np.zeros(capacity, np.int64)
        self.values = np.full((capacity, width), np.nan)
        self.size = 0
        self.stride = 1
        self._seen = 0

    def append(self, stamp_ns: int, values: np.ndarray | Sequence[float]) -> None:
        """Append one row unless the current stride skips it."""
        self._seen += 1
        if (self._seen - 1) % self.stride:
            return
        if self.size == self.t.size:
            half = self.size // 2
            self.t[:half] = self.t[0:self.size:2][:half]
            self.values[:half] = self.values[0:self.size:2][:half]
            self.size = half
            self.stride *= 2
        self.t[self.size] = stamp_ns
        self.values[self.size] = values
        self.size += 1

    def extend(self, stamps_ns: np.ndarray, values: np.ndarray) -> None:
        """
        Append rows ``stamps_ns`` (n,) int64, ``values`` (n, width): as n calls of :meth:`append`.

        The rows each stride keeps are picked by slicing, not one call per row.
        """
        n, i = len(stamps_ns), 0
        while i < n:
            first = i + (-self._seen) % self.stride
            if first >= n:
                break
            if self.size == self.t.size:
                # The kept row that finds the buffer full: compact, then store it (as append).
                self._seen += first - i
                self.append(stamps_ns[first], values[first])
                i = first + 1
                continue
            picks = np.arange(first, n, self.stride)[:self.t.size - self.size]
            self.t[self.size:self.size + picks.size] = stamps_ns[picks]
            self.values[self.size:self.size + picks.size] = values[picks]
            self.size += picks.size
            last = int(picks[-1]) + 1
            self._seen += last - i
            i = last
        self._seen += n - i

    def widen(self, width: int) -> None:
        """Grow to ``width`` values per row (new columns NaN in the rows so far)."""
        extra = width - self.values.shape[1]
        if extra > 0:
            self.values = np.hstack([self.values, np.full((self.values.shape[0], extra), np.nan)])

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (t_ns (k,), values (k, width))."""
        return self.t[:self.size].copy(), self.values[:self.size].copy()


class Intervals:
    """Merged time intervals (ns) with a total, capped at MAX_INTERVALS entries."""

    def __init__(self, join_ns: int = 0):
        """Intervals closer than ``join_ns`` are merged."""
        self.join_ns = int(join_ns)
        self.spans: list[list[int]] = []
        self.total_ns = 0
        self.dropped = 0

    def add(self, start_ns: int, end_ns: int) -> None:
        """Add [start_ns, end_ns]."""
        start_ns, end_ns = int(start_ns), int(end_ns)
        if end_ns < start_ns:
            return
        if self.spans and start_ns - self.spans[-1][1] <= self.join_ns:
            last = self.spans[-1]
            self.total_ns += max(0, end_ns - max(last[1], start_ns))
            last[1] = max(last[1], end_ns)
            return
        self.total_ns += end_ns - start_ns
        if len(self.spans) < MAX_INTERVALS:
            self.spans.append([start_ns, end_ns])
        else:
            self.dropped += 1

    def overlaps(self, start_ns: int, end_ns: int) -> bool:
        """Return True if [start_ns, end_ns] touches the last few intervals."""
        return any(a <= end_ns and start_ns <= b for a, b in self.spans[-4:])


@dataclass
class Cascade:
    """
    Spectra against speed: mean amplitude per linear speed bin.

    ``edges_rpm`` (n_bins + 1,), ``freqs_hz`` (n_freq,), ``amplitude_sum``
    (n_bins, n_freq, n_channels) of peak m/s^2, ``count`` (n_bins,);
    ``peaks`` (n_bins, n_peak_bins) counts of measured spectral peaks on the
    Campbell plane with ``peak_edges_hz`` (n_peak_bins + 1,). The spectra's
    arrays are sized by the first frame added (None before).
    """

    edges_rpm: np.ndarray
    peak_edges_hz: np.ndarray
    peaks: np.ndarray
    freqs_hz: Optional[np.ndarray] = None
    amplitude_sum: Optional[np.ndarray] = None
    count: Optional[np.ndarray] = None
    channels: tuple[str, ...] = ()
    skipped: int = 0

    @classmethod
    def over(cls, top_rpm: float, n_bins: int, max_hz: float) -> 'Cascade':
        """Return an empty cascade: ``n_bins`` speed rows on [0, top_rpm], peaks to ``max_hz``."""
        return cls(np.linspace(0.0, top_rpm, n_bins + 1),
                   peak_edges_hz=np.linspace(0.0, max_hz, PEAK_BINS + 1),
                   peaks=np.zeros((n_bins, PEAK_BINS), np.int64))

    def add(self, frame: SpectrumFrame, rpm: float, channels: Sequence[str]) -> None:
        """Add one SpectrumFrame taken at ``rpm`` (columns ``channels``)."""
        i = int(np.searchsorted(self.edges_rpm, rpm, side='right')) - 1
        if not 0 <= i < self.edges_rpm.size - 1:
            return
        if self.freqs_hz is None or self.amplitude_sum is None or self.count is None:
            keep = frame.freqs_hz <= self.peak_edges_hz[-1]
            self.freqs_hz = frame.freqs_hz[keep]
            self.channels = tuple(channels)
            # Channel-major in memory like a frame's amplitude (n_channels, n_freq): the sum
            # of a frame runs over contiguous memory on both sides.
            self.amplitude_sum = np.zeros((self.edges_rpm.size - 1, len(channels),
                                           self.freqs_hz.size)).transpose(0, 2, 1)
            self.count = np.zeros(self.edges_rpm.size - 1, np.int64)
        if tuple(channels) != self.channels or frame.freqs_hz.size < self.freqs_hz.size or \
                frame.freqs_hz[1] != self.freqs_hz[1]:
            self.skipped += 1
            return
        self.amplitude_sum[i] += frame.amplitude[:self.freqs_hz.size]
        self.count[i] += 1

    def add_peaks(self, rpm: float, freqs_hz: np.ndarray) -> None:
        """Count measured peak frequencies ``freqs_hz`` (k,) seen at ``rpm``."""
        i = int(np.searchsorted(self.edges_rpm, rpm, side='right')) - 1
        if not 0 <= i < self.edges_rpm.size - 1 or not np.size(freqs_hz):
            return
        row, top = self.peaks[i], self.peak_edges_hz.size - 1
        # A few peaks a spectrum: counted one by one (np.add.at costs more than the loop).
        for j in (np.searchsorted(self.peak_edges_hz, freqs_hz, side='right') - 1).tolist():
            if 0 <= j < top:
                row[j] += 1


@dataclass
class Coverage:
    """
    What the bag held and what was missing.

    Times in ns (None before the first item); ``stream_gaps`` holes in the
    vibration stream, ``speed_gaps`` speed silent longer than the stale
    timeout, ``sensor_problems`` channel -> {kind: Intervals} (NaN/inf,
    clipped, flat-lined), ``channel_time_ns`` channel -> time with data,
    ``damaged`` the source's error text when the bag ended in damage.
    """

    first_ns: Optional[int] = None
    last_ns: Optional[int] = None
    vibration_first_ns: Optional[int] = None
    vibration_last_ns: Optional[int] = None
    speed_first_ns: Optional[int] = None
    speed_last_ns: Optional[int] = None
    stream_gaps: Intervals = field(default_factory=Intervals)
    speed_gaps: Intervals = field(default_factory=Intervals)
    sensor_problems: dict[str, dict[str, Intervals]] = field(default_factory=dict)
    channel_time_ns: dict[str, int] = field(default_factory=dict)
    damaged: str = ''
    blocks: int = 0
    speed_samples: int = 0

    def mark(self, stamp_ns: int) -> None:
        """Widen [first_ns, last_ns] to hold ``stamp_ns``."""
        self.first_ns = stamp_ns if self.first_ns is None else min(self.first_ns, stamp_ns)
        self.last_ns = stamp_ns if self.last_ns is None else max(self.last_ns, stamp_ns)
