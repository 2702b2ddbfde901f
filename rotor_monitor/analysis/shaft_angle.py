"""
Continuous shaft angle of the reference shaft from its speed samples (no ROS).

The shaft angle theta(t) comes from the speed samples of the reference
shaft: integrated from the speed (trapezoid) or, where the JointState
position carries a tach/encoder angle, the unwrapped measured angle. Between
speed samples it is the cubic Hermite curve through the angles with the
speeds as slopes (exact for a linear ramp). The order tracker
(:mod:`rotor_monitor.analysis.order_tracking`) and the comparator resample
vibration on this angle.
"""
import bisect
import math

import numpy as np
from rotor_model.units import NS

TWO_PI = 2.0 * math.pi


class ShaftAngle:
    """
    Bounded record of the reference shaft's speed samples and continuous angle.

    :meth:`append` adds one sample (rad/s, optional measured angle in rad);
    :meth:`angle_at` gives the angle at any covered time (ns). The measured
    angle, when given, is unwrapped against the integrated speed and
    replaces it, so phases are against the key phasor
    (``phase_reference`` 'tach'); otherwise against the integrated angle of
    the first sample after a restart ('integrated').
    """

    def __init__(self, max_gap_s: float = 1.0, capacity: int = 256) -> None:
        """Keep up to ``capacity`` samples; a gap longer than ``max_gap_s`` restarts."""
        self.max_gap_ns = int(max_gap_s * NS)
        self.t = np.zeros(capacity, np.int64)
        self.omega = np.zeros(capacity)
        self.angle = np.zeros(capacity)
        self.size = 0
        self.restarts = 0
        self.phase_reference = 'integrated'
        # The newest sample as Python scalars (meaningful while size > 0): numpy scalar
        # indexing per append costs more.
        self._last = (0, 0.0, 0.0)

    def reset(self) -> None:
        """Forget every sample (the next one starts a new angle reference)."""
        self.size = 0
        self.phase_reference = 'integrated'

    @property
    def start_ns(self) -> int | None:
        """Time (ns) of the oldest kept sample, or None."""
        return int(self.t[0]) if self.size else None

    @property
    def end_ns(self) -> int | None:
        """Time (ns) of the newest sample, or None."""
        return int(self.t[self.size - 1]) if self.size else None

    def append(self, stamp_ns: int, omega: float, position: float | None = math.nan) -> bool:
        """
        Add one speed sample; return True if it restarted the angle (gap or first).

        Samples not later than the last one are ignored (returns False).
        """
        restarted = False
        last_t, last_omega, last_angle = self._last
        if self.size and stamp_ns <= last_t:
            return False
        if self.size and stamp_ns - last_t > self.max_gap_ns:
            self.reset()
            self.restarts += 1
        if self.size == self.t.size:
            self.trim(int(self.t[self.size // 2]))
        if position is None:
            position = math.nan
        measured = math.isfinite(position)
        if not self.size:
            restarted = True
            angle = float(position) if measured else 0.0
            self.phase_reference = 'tach' if measured else 'integrated'
        else:
            dt = (stamp_ns - last_t) / NS
            angle = last_angle + 0.5 * (omega + last_omega) * dt
            if measured:
                if self.phase_reference != 'tach':
                    # First angle reading: move the whole record onto the key phasor.
                    shift = float(position) - angle
                    self.angle[:self.size] += shift
                    angle += shift
                    self.phase_reference = 'tach'
                angle = position + TWO_PI * round((angle - position) / TWO_PI)
        i = self.size
        self.t[i], self.omega[i], self.angle[i] = stamp_ns, omega, angle
        # As stored (int64, float64): the numbers angle_at uses, without reading them back.
        self._last = (int(stamp_ns), float(omega), float(angle))
        self.size += 1
        return restarted

    def trim(self, before_ns: int) -> None:
        """Drop samples no longer needed for times >= ``before_ns`` (keeps one before it)."""
        k = int(np.searchsorted(self.t[:self.size], before_ns, side='right')) - 1
        if k > 0:
            n = self.size - k
            for a in (self.t, self.omega, self.angle):
                a[:n] = a[k:self.size]
            self.size = n

    def angle_at(self, times_ns: np.ndarray) -> np.ndarray:
        """
        Return the shaft angle (rad) at ``times_ns`` (n,) int64.

        Cubic Hermite between samples (angles, speeds as slopes); outside
        the record the angle runs on at the first / last sample's speed (a
        cubic extrapolated past its interval amplifies speed noise).
        """
        t, w, a = self.t[:self.size], self.omega[:self.size], self.angle[:self.size]
        times_ns = np.asarray(times_ns)
        if self.size < 2:
            return a[0] + w[0] * (times_ns - t[0]) / NS
        if times_ns.ndim == 1 and times_ns.size > 1 and \
                bool(np.all(times_ns[1:] >= times_ns[:-1])):
            return self._angle_sorted(times_ns)
        k = np.clip(self._interval(times_ns) - 1, 0, self.size - 2)
        first, last = int(k.min()), int(k.max())
        h, a0, hw0, c2, c3 = self._cubic(first, last)[:, k - first]
        theta = _horner(np.clip((times_ns - t[k]) / NS / h, 0.0, 1.0), a0, hw0, c2, c3)
        if np.any(times_ns > t[-1]) or np.any(times_ns < t[0]):
            # Beyond the record: constant speed from the nearest end.
            theta = theta + np.where(times_ns > t[-1], w[-1] * (times_ns - t[-1]) / NS, 0.0) + \
                np.where(times_ns < t[0], w[0] * (times_ns - t[0]) / NS, 0.0)
        return theta

    def _angle_sorted(self, times_ns: np.ndarray) -> np.ndarray:
        """
        Return :meth:`angle_at` of non-decreasing ``times_ns`` (n,), n >= 2, the same numbers.

        A segment of a vibration block spans a few dozen speed samples: the
        interval of each time comes from where the few sample times fall
        among the times (not one search per time), and each interval's
        coefficients are repeated over its run of times.
        """
        t, w = self.t[:self.size], self.omega[:self.size]
        first, last = np.clip(np.searchsorted(t, times_ns[[0, -1]], side='right') - 1,
                              0, self.size - 2).tolist()
        # Runs of times per interval: interval j > first begins at the first time >= t[j]
        # (searchsorted(t, time, 'right') turned round).
        bounds = np.empty(last - first + 2, np.intp)
        bounds[0], bounds[-1] = 0, times_ns.size
        bounds[1:-1] = np.searchsorted(times_ns, t[first + 1:last + 1], side='left')
        counts = bounds[1:] - bounds[:-1]
        h, a0, hw0, c2, c3 = np.repeat(self._cubic(first, last), counts, axis=1)
        s = (times_ns - np.repeat(t[first:last + 1], counts)) / NS
        s /= h
        theta = _horner(np.minimum(np.maximum(s, 0.0, out=s), 1.0, out=s), a0, hw0, c2, c3)
        # Beyond the record (a prefix and a suffix of sorted times): constant end speed.
        after = int(np.searchsorted(times_ns, t[-1], side='right'))
        if after < times_ns.size:
            theta[after:] += w[-1] * (times_ns[after:] - t[-1]) / NS
        before = int(np.searchsorted(times_ns, t[0], side='left'))
        if before:
            theta[:before] += w[0] * (times_ns[:before] - t[0]) / NS
        return theta

    def _cubic(self, first: int, last: int) -> np.ndarray:
        """
        Return rows (h, a0, h w0, c2, c3) (5, m) of the Hermite intervals ``first``..``last``.

        On interval k (samples k and k + 1, h = t[k + 1] - t[k] in s) the
        angle is a0 + s (h w0 + s (c2 + s c3)), s = (t - t[k]) / h in [0, 1].
        """
        t, w, a = self.t[:self.size], self.omega[:self.size], self.angle[:self.size]
        out = np.empty((5, last - first + 1))
        h, a0, hw0, c2, c3 = out
        a1 = a[first + 1:last + 2]
        np.divide(t[first + 1:last + 2] - t[first:last + 1], NS, out=h)
        a0[:] = a[first:last + 1]
        np.multiply(h, w[first:last + 1], out=hw0)
        hw1 = h * w[first + 1:last + 2]
        c2[:] = 3.0 * (a1 - a0) - 2.0 * hw0 - hw1
        c3[:] = 2.0 * (a0 - a1) + hw0 + hw1
        return out

    def _interval(self, times_ns: np.ndarray) -> np.ndarray:
        """
        Return searchsorted(t, times_ns, side='right') (n,) over the kept samples.

        Searched only among the samples around [min, max] of ``times_ns``: the
        whole record (up to ``capacity`` samples) is mostly far older.
        """
        t = self.t[:self.size]
        low, high = np.min(times_ns), np.max(times_ns)
        if math.isfinite(low) and math.isfinite(high):
            # Integer keys (a float key converts the whole int64 record), one sample of
            # slack for float rounding, then checked as searchsorted compares.
            first = max(int(np.searchsorted(t, math.floor(low), side='right')) - 2, 0)
            last = min(int(np.searchsorted(t, math.floor(high), side='right')) + 1, t.size)
            if (first == 0 or t[first - 1] <= low) and (last == t.size or t[last] > high):
                return np.searchsorted(t[first:last], times_ns, side='right') + first
        return np.searchsorted(t, times_ns, side='right')

    def omega_at(self, times_ns: np.ndarray) -> np.ndarray:
        """Return the shaft speed (rad/s) at ``times_ns``, linear between samples."""
        t, w = self.t[:self.size], self.omega[:self.size]
        if np.ndim(times_ns) == 0 and self.size:
            # One time (a segment's stamp): np.interp's own steps on the samples around it.
            # np.interp compares in float, where int64 stamps round to 256 ns: its interval
            # starts at the last sample not after the time in ns, or a later one equal in float.
            x = float(times_ns)
            end = int(np.searchsorted(t, times_ns, side='right'))
            while end < self.size and float(t[end]) <= x:
                end += 1
            around = slice(max(end - 2, 0), end + 1)
            return np.asarray(_interp_one(x, [float(v) for v in t[around].tolist()],
                                          w[around].tolist()))
        return np.interp(times_ns, t, w)


def _interp_one(x: float, xp: list[float], fp: list[float]) -> float:
    """
    Return np.interp(x, xp, fp) of one time ``x`` on a few samples, the same number.

    ``xp`` (n >= 1,) non-decreasing, ``fp`` (n,). numpy's own steps: the
    interval of the last sample not after ``x`` (equal times in float: the
    last one), the end values outside, the sample's value on a sample, else
    the slope from the left end (from the right end if that gives NaN).
    Python floats: np.interp's argument handling costs more than the numbers.
    """
    if x != x:
        return x
    if x > xp[-1]:
        return fp[-1]
    if x < xp[0]:
        return fp[0]
    j = bisect.bisect_right(xp, x) - 1
    if j == len(xp) - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    value = slope * (x - xp[j]) + fp[j]
    if value != value:
        value = slope * (x - xp[j + 1]) + fp[j + 1]
        if value != value and fp[j] == fp[j + 1]:
            value = fp[j]
    return value


def _horner(s: np.ndarray, c0: np.ndarray, c1: np.ndarray, c2: np.ndarray,
            c3: np.ndarray) -> np.ndarray:
    """Return c0 + s (c1 + s (c2 + s c3)), elementwise (the Hermite cubic in powers of s)."""
    out = s * c3
    out += c2
    out *= s
    out += c1
    out *= s
    out += c0
    return out
