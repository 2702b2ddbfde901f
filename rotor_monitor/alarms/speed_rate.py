"""Robust speed rate (rpm/s) from the tach speed samples, for the critical-speed dwell logic."""
import math

import numpy as np
from rotor_model.units import NS


class SpeedRate:
    """
    Robust rate of change of the speed (rpm/s) over the last ``window_s``.

    The rate is the median of the slopes between speed samples half the
    kept samples apart (a Theil-Sen style estimate over about 0.5 s of a
    1 s window): tach quantisation noise and a single bad sample do not move
    it (a speed sampled slower than once per window uses its last two
    samples). It is re-estimated when a sample comes ``update_s`` or more of
    message time after the last estimate (so the value depends on the
    samples only, never on who reads it). NaN before two samples.
    """

    def __init__(self, window_s: float = 1.0, update_s: float = 0.1,
                 capacity: int = 4096) -> None:
        """Keep the samples of the last ``window_s`` (at most ``capacity``)."""
        self.window_ns = int(window_s * NS)
        self.update_ns = int(update_s * NS)
        self._t = np.zeros(capacity, np.int64)
        self._rpm = np.zeros(capacity)
        self._size = 0
        self._rate = math.nan
        self._estimated_ns: int | None = None

    def reset(self) -> None:
        """Forget every sample (after stale speed)."""
        self._size = 0
        self._rate = math.nan
        self._estimated_ns = None

    def append(self, stamp_ns: int, rpm: float) -> None:
        """Add one speed sample (stamps increasing); re-estimate the rate when due."""
        size = self._size
        if size == self._t.size:
            keep = min(size // 2, size - int(np.searchsorted(
                self._t[:size], stamp_ns - self.window_ns)))
            self._t[:keep] = self._t[size - keep:size]
            self._rpm[:keep] = self._rpm[size - keep:size]
            size = keep
        self._t[size] = stamp_ns
        self._rpm[size] = rpm
        self._size = size + 1
        estimated_ns = self._estimated_ns
        if estimated_ns is not None and stamp_ns - estimated_ns < self.update_ns:
            return
        self._estimate(stamp_ns)

    def extend(self, stamps_ns: list[int], rpm: list[float]) -> list[float] | None:
        """
        Add samples as :meth:`append` one by one would; return the rate after each (rpm/s).

        ``stamps_ns`` increasing after the last sample, ``rpm`` the same
        length. None, and nothing added, when they do not fit in the free
        capacity (append them one by one: the oldest are dropped first).
        """
        size, n = self._size, len(stamps_ns)
        if size + n > self._t.size:
            return None
        self._t[size:size + n] = stamps_ns
        self._rpm[size:size + n] = rpm
        rates = []
        update_ns = self.update_ns
        for stamp_ns in stamps_ns:
            size += 1
            self._size = size
            estimated_ns = self._estimated_ns
            if estimated_ns is None or stamp_ns - estimated_ns >= update_ns:
                self._estimate(stamp_ns)
            rates.append(self._rate)
        return rates

    def state(self) -> tuple[int, float, int | None]:
        """Return what :meth:`restore` needs to undo the samples added after this call."""
        return self._size, self._rate, self._estimated_ns

    def restore(self, state: tuple[int, float, int | None]) -> None:
        """Undo every sample added (by :meth:`extend`) since :meth:`state` gave ``state``."""
        self._size, self._rate, self._estimated_ns = state

    def _estimate(self, stamp_ns: int) -> None:
        """Re-estimate the rate over the window ending at ``stamp_ns``, the newest sample."""
        first = int(np.searchsorted(self._t[:self._size], stamp_ns - self.window_ns))
        # A speed slower than one sample per window: the last two samples.
        first = max(min(first, self._size - 2), 0)
        t, rpm_kept = self._t[first:self._size], self._rpm[first:self._size]
        half = t.size // 2
        if half:
            slopes = (rpm_kept[half:] - rpm_kept[:t.size - half]) / (t[half:] - t[:t.size - half])
            # np.sort beats np.median's overhead on these ~50 values.
            slopes.sort()
            mid = slopes.size // 2
            median = slopes[mid] if slopes.size % 2 else 0.5 * (slopes[mid - 1] + slopes[mid])
            self._rate = float(median) * NS
            self._estimated_ns = stamp_ns

    @property
    def rpm_s(self) -> float:
        """Speed rate (rpm/s) estimated at the latest due sample; NaN before two samples."""
        return self._rate
