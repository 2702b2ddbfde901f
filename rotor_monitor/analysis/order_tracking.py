"""
Computed order tracking: vibration resampled to the shaft-angle domain (no ROS).

The shaft angle theta(t) comes from the speed samples of the reference
shaft: integrated from the speed (trapezoid) or, where the JointState
position carries a tach/encoder angle, the unwrapped measured angle. Between
speed samples it is the cubic Hermite curve through the angles with the
speeds as slopes (exact for a linear ramp).

Resampling (Fyfe & Munck computed order tracking) is done by integrating
the signal over angle and differencing at a uniform angle grid of
``samples_per_rev`` bins per revolution: each angle sample is the mean of the
(linearly interpolated) signal over its bin. That box-car average follows
the speed, so it is an anti-alias filter tracking the orders (nulls on the
aliases of the low orders); its order response sinc(order/samples_per_rev)
is divided out of every order amplitude.

Order amplitudes are complex peak accelerations (m/s^2) with the phase
convention of :func:`rotor_monitor.analysis.dsp.order_amplitudes` (a signal
A cos(order * theta + phi) reads A exp(j phi)); with a rectangular window
over a whole number of revolutions exact orders are orthogonal (no leakage
between 0.5x, 1x, 1.5x ...). Processing is block by block with bounded state:
a vibration block is held only until speed samples cover it.
"""
from dataclasses import dataclass
import math

import numpy as np
from rotor_model.errors import ConfigError
from rotor_monitor.analysis.dsp import order_amplitudes, segment_spectra
from rotor_monitor.analysis.prediction import RPM_PER_RAD_S

NS = 1_000_000_000
TWO_PI = 2.0 * math.pi
DIRECTIONS = ('run-up', 'coast-down', 'steady')


@dataclass(frozen=True)
class OrderTrackingConfig:
    """
    Settings of the computed order tracking.

    ``samples_per_rev`` angle-domain samples per revolution (even, >= 8);
    ``revolutions`` revolutions per order-track point and ``hop_revolutions``
    between points; ``window`` a scipy.signal window ('boxcar' keeps exact
    orders orthogonal); ``spectrum_revolutions`` revolutions per order
    spectrum (order resolution 1/spectrum_revolutions); ``min_speed_rpm``
    below it nothing is tracked; ``max_speed_gap_s`` a longer gap between
    speed samples restarts the angle (phase reference lost);
    ``direction_rate_rpm_s`` speed rate that separates run-up / coast-down
    from steady running, smoothed over ``direction_time_constant_s`` (low:
    a slow sweep, a few rpm/s, is still a pass through the criticals).
    """

    samples_per_rev: int = 64
    revolutions: int = 2
    hop_revolutions: int = 1
    window: str = 'boxcar'
    spectrum_revolutions: int = 16
    min_speed_rpm: float = 60.0
    max_speed_gap_s: float = 1.0
    direction_rate_rpm_s: float = 1.0
    direction_time_constant_s: float = 2.0

    def __post_init__(self):
        """Reject settings that cannot track orders, naming the field."""
        if int(self.samples_per_rev) < 8 or int(self.samples_per_rev) % 2:
            raise ConfigError(f'samples_per_rev={self.samples_per_rev}, must be even and >= 8')
        for name in ('revolutions', 'hop_revolutions', 'spectrum_revolutions'):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f'{name}={getattr(self, name)}, must be >= 1 revolution')
        if not self.min_speed_rpm > 0:
            raise ConfigError(f'min_speed_rpm={self.min_speed_rpm}, must be > 0 rpm')
        if not self.max_speed_gap_s > 0:
            raise ConfigError(f'max_speed_gap_s={self.max_speed_gap_s}, must be > 0 s')

    @property
    def max_order(self):
        """Return the highest order the angle sampling resolves (samples_per_rev / 4)."""
        return self.samples_per_rev / 4.0


def boxcar_gain(orders, samples_per_rev):
    """Return the order response sinc(order / samples_per_rev) (n_orders,) of the bin averages."""
    return np.sinc(np.asarray(orders, dtype=np.float64) / float(samples_per_rev))


def angle_integral(theta, samples):
    """
    Return the running integral of the signal over angle at the samples.

    ``theta`` (n,) increasing shaft angle (rad); ``samples`` (n, n_channels).
    Returns (n, n_channels) of the integral of the linearly interpolated
    signal (trapezoid), 0 at the first sample.
    """
    d_theta = np.diff(theta)[:, None]
    steps = 0.5 * (samples[1:] + samples[:-1]) * d_theta
    return np.concatenate([np.zeros((1, samples.shape[1])), np.cumsum(steps, axis=0)])


def integral_at(theta, samples, integral, grid):
    """
    Evaluate the angle integral of a linearly interpolated signal at ``grid``.

    ``theta`` (n,), ``samples`` and ``integral`` (n, n_channels) as from
    :func:`angle_integral`; ``grid`` (m,) angles inside [theta[0], theta[-1]].
    Exact for the piecewise-linear signal (quadratic in each interval).
    """
    k = np.clip(np.searchsorted(theta, grid, side='right') - 1, 0, theta.size - 2)
    h = theta[k + 1] - theta[k]
    s = (grid - theta[k])[:, None]
    slope = (samples[k + 1] - samples[k]) / np.where(h > 0, h, 1.0)[:, None]
    return integral[k] + samples[k] * s + 0.5 * slope * s * s


def resample_to_angle(theta, samples, grid):
    """
    Return the bin means (m - 1, n_channels) of the signal between consecutive ``grid`` angles.

    ``theta`` (n,) increasing shaft angle of each sample (rad), ``samples``
    (n, n_channels), ``grid`` (m,) increasing angles within the samples.
    """
    integral = angle_integral(theta, samples)
    at_grid = integral_at(theta, samples, integral, grid)
    return np.diff(at_grid, axis=0) / np.diff(grid)[:, None]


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

    def __init__(self, max_gap_s=1.0, capacity=256):
        """Keep up to ``capacity`` samples; a gap longer than ``max_gap_s`` restarts."""
        self.max_gap_ns = int(max_gap_s * NS)
        self.t = np.zeros(capacity, np.int64)
        self.omega = np.zeros(capacity)
        self.angle = np.zeros(capacity)
        self.size = 0
        self.restarts = 0
        self.phase_reference = 'integrated'
        self._last = None

    def reset(self):
        """Forget every sample (the next one starts a new angle reference)."""
        self.size = 0
        self.phase_reference = 'integrated'

    @property
    def start_ns(self):
        """Time (ns) of the oldest kept sample, or None."""
        return int(self.t[0]) if self.size else None

    @property
    def end_ns(self):
        """Time (ns) of the newest sample, or None."""
        return int(self.t[self.size - 1]) if self.size else None

    def append(self, stamp_ns, omega, position=math.nan):
        """
        Add one speed sample; return True if it restarted the angle (gap or first).

        Samples not later than the last one are ignored (returns False).
        """
        restarted = False
        # The newest sample as Python scalars: numpy scalar indexing per call costs more.
        last_t, last_omega, last_angle = self._last if self.size else (None, None, None)
        if self.size and stamp_ns <= last_t:
            return False
        if self.size and stamp_ns - last_t > self.max_gap_ns:
            self.reset()
            self.restarts += 1
        if self.size == self.t.size:
            self.trim(int(self.t[self.size // 2]))
        measured = position is not None and math.isfinite(position)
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
        # Read back: the stored (int64, float64) values are what angle_at uses.
        self._last = (int(self.t[i]), float(self.omega[i]), float(self.angle[i]))
        self.size += 1
        return restarted

    def trim(self, before_ns):
        """Drop samples no longer needed for times >= ``before_ns`` (keeps one before it)."""
        k = int(np.searchsorted(self.t[:self.size], before_ns, side='right')) - 1
        if k > 0:
            n = self.size - k
            for a in (self.t, self.omega, self.angle):
                a[:n] = a[k:self.size]
            self.size = n

    def angle_at(self, times_ns):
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
        k = np.clip(self._interval(times_ns) - 1, 0, self.size - 2)
        h = (t[k + 1] - t[k]) / NS
        s = np.clip((times_ns - t[k]) / NS / h, 0.0, 1.0)
        a0, a1, hw0, hw1 = a[k], a[k + 1], h * w[k], h * w[k + 1]
        # Hermite basis collected in powers of s (Horner form).
        theta = a0 + s * (hw0 + s * (3.0 * (a1 - a0) - 2.0 * hw0 - hw1 +
                                     s * (2.0 * (a0 - a1) + hw0 + hw1)))
        if np.any(times_ns > t[-1]) or np.any(times_ns < t[0]):
            # Beyond the record: constant speed from the nearest end.
            theta = theta + np.where(times_ns > t[-1], w[-1] * (times_ns - t[-1]) / NS, 0.0) + \
                np.where(times_ns < t[0], w[0] * (times_ns - t[0]) / NS, 0.0)
        return theta

    def _interval(self, times_ns):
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

    def omega_at(self, times_ns):
        """Return the shaft speed (rad/s) at ``times_ns``, linear between samples."""
        return np.interp(times_ns, self.t[:self.size], self.omega[:self.size])


@dataclass
class OrderPoint:
    """
    One order-track point: ``revolutions`` shaft revolutions of every channel.

    ``stamp_ns`` time of the middle of the revolutions; ``speed_rpm`` their
    mean reference speed; ``direction`` one of DIRECTIONS; ``orders``
    (n_orders,); ``amplitude`` complex (n_orders, n_channels) peak
    acceleration m/s^2 and phase against ``phase_reference`` ('tach' or
    'integrated').
    """

    stamp_ns: int
    speed_rpm: float
    direction: str
    orders: np.ndarray
    amplitude: np.ndarray
    phase_reference: str


@dataclass
class OrderSpectrum:
    """
    Order spectrum over ``spectrum_revolutions`` revolutions.

    ``orders`` (n_bins,) order axis; ``amplitude`` (n_bins, n_channels) peak
    m/s^2 (box-car response divided out); ``speed_rpm`` mean speed.
    """

    stamp_ns: int
    speed_rpm: float
    direction: str
    orders: np.ndarray
    amplitude: np.ndarray


@dataclass
class OrderTrackerOutput:
    """What one call produced: order-track points and order spectra, oldest first."""

    points: list
    spectra: list


class OrderTracker:
    """
    Streaming computed order tracking of one multi-channel vibration stream.

    Feed speed samples (:meth:`on_speed`) and vibration blocks
    (:meth:`on_vibration`) in arrival order; each call returns an
    OrderTrackerOutput. ``orders`` (n_orders,) the tracked orders;
    ``reference_shaft`` the JointState name ('' = first entry);
    ``min_chunk`` pending samples a speed sample waits for before it
    resamples (vibration blocks always do). State is bounded: time
    samples wait only until the speed covers them, the angle buffer holds
    at most one order spectrum.
    """

    def __init__(self, orders, config=OrderTrackingConfig(), reference_shaft=''):
        """Track ``orders`` with ``config``."""
        self.config = config
        self.orders = np.asarray(sorted(float(o) for o in orders), dtype=np.float64)
        if not self.orders.size or np.any(self.orders <= 0):
            raise ConfigError(f'orders={list(orders)}: need at least one order > 0')
        if self.orders[-1] > config.max_order:
            raise ConfigError(f'order {self.orders[-1]:g} above max_order {config.max_order:g} '
                              f'of samples_per_rev={config.samples_per_rev}')
        self.reference_shaft = reference_shaft
        self.min_chunk = 2048
        self.angle = ShaftAngle(config.max_speed_gap_s)
        self.gain = boxcar_gain(self.orders, config.samples_per_rev)
        self.channels = ()
        self.fs = math.nan
        self.counters = {'points': 0, 'spectra': 0, 'restarts': 0, 'dropped_samples': 0}
        self._rate_rpm_s = 0.0
        self._last_point = None
        self._restart_stream()

    # -- inputs -----------------------------------------------------------
    def on_speed(self, sample):
        """Feed one SpeedSample (reference shaft chosen by name)."""
        names = tuple(sample.names)
        ref = self.reference_shaft
        if not names or (ref and ref not in names):
            return OrderTrackerOutput([], [])
        i = names.index(ref) if ref else 0
        omega = float(sample.velocity_rad_s[i])
        if not math.isfinite(omega):
            return OrderTrackerOutput([], [])
        position = math.nan if sample.position_rad is None else float(sample.position_rad[i])
        if self.angle.append(int(sample.stamp_ns), omega, position):
            self._restart_angle()
        # Resample in chunks, not per speed sample: the per-call cost dominates small chunks.
        if self._pending_n and (sample.stamp_ns - self._pending_start) * self.fs >= \
                self.min_chunk * NS:
            return self._advance()
        return OrderTrackerOutput([], [])

    def on_vibration(self, block):
        """Feed one VibrationBlock; a gap or a channel/rate change restarts the stream."""
        n = block.samples.shape[0]
        if not n:
            return OrderTrackerOutput([], [])
        fs = float(block.sample_rate_hz)
        if tuple(block.channels) != self.channels or fs != self.fs:
            self.channels, self.fs = tuple(block.channels), fs
            self._restart_stream()
        elif self._next_ns is not None and abs(block.stamp_ns - self._next_ns) > 1.5 * NS / fs:
            self._restart_stream()
        samples = np.asarray(block.samples, dtype=np.float64)
        samples = np.where(np.isfinite(samples), samples, 0.0)
        if self._pending_start is None:
            self._pending_start = int(block.stamp_ns)
        self._pending.append(samples)
        self._pending_n += n
        self._next_ns = int(block.stamp_ns) + int(round(n * NS / fs))
        out = self._advance()
        limit = int(fs * 2 * self.config.max_speed_gap_s)
        if self._pending_n > limit:
            # No speed for this long: the samples can never be tracked; keep memory bounded.
            data = np.concatenate(self._pending)
            excess = self._pending_n - limit
            self._pending, self._pending_n = [data[excess:]], limit
            self._pending_start += int(round(excess * NS / fs))
            self.counters['dropped_samples'] += excess
        return out

    # -- state ------------------------------------------------------------
    def _restart_stream(self):
        """Drop time and angle samples (new stream, gap or channel change)."""
        self._pending, self._pending_n, self._pending_start = [], 0, None
        self._next_ns = None
        self._restart_angle()

    def _restart_angle(self):
        """Drop the angle-domain buffer and the carried sample (angle reference changed)."""
        if getattr(self, '_carry', None) is not None:
            self.counters['restarts'] += 1
        self._carry = None
        self._grid_next = None
        self._tail = None
        self._origin_ns = None
        self._bins, self._bin_times, self._offsets = [], [], [0, 0]

    def _take_covered(self):
        """Pop the pending time samples the speed record covers: (times_ns, samples) or None."""
        if not self._pending_n or not self.angle.size:
            return None
        dt = NS / self.fs
        start = self._pending_start
        times = start + np.round(np.arange(self._pending_n) * dt).astype(np.int64)
        data = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        early = int(np.searchsorted(times, self.angle.start_ns, side='left'))
        covered = int(np.searchsorted(times, self.angle.end_ns, side='right'))
        self.counters['dropped_samples'] += early
        if covered >= self._pending_n:
            self._pending, self._pending_n, self._pending_start = [], 0, None
        else:
            self._pending = [data[covered:]]
            self._pending_n -= covered
            self._pending_start = start + int(round(covered * dt))
        if covered <= early:
            return None
        return times[early:covered], data[early:covered]

    def _advance(self):
        """Resample what the speed covers, emit complete order points and spectra."""
        out = OrderTrackerOutput([], [])
        taken = self._take_covered()
        if taken is None:
            return out
        times, data = taken
        theta = self.angle.angle_at(times)
        omega = self.angle.omega_at(times)
        self.angle.trim(int(times[-1]))
        slow = omega * RPM_PER_RAD_S < self.config.min_speed_rpm
        if np.any(slow):
            # Track only the part after the last slow sample; restart the angle grid there.
            last_slow = int(np.flatnonzero(slow)[-1])
            self._restart_angle()
            times, data, theta = times[last_slow + 1:], data[last_slow + 1:], \
                theta[last_slow + 1:]
            if times.size < 2:
                return out
        if self._carry is not None:
            times = np.concatenate([[self._carry[0]], times])
            theta = np.concatenate([[self._carry[1]], theta])
            data = np.concatenate([self._carry[2][None, :], data])
        self._carry = (times[-1], theta[-1], data[-1].copy())
        if theta.size < 2 or not np.all(np.diff(theta) > 0):
            return out
        d_theta = TWO_PI / self.config.samples_per_rev
        integral = angle_integral(theta, data)
        if self._grid_next is None:
            # First grid point of a stream: the integral there starts the differences.
            first = int(math.ceil(theta[0] / d_theta))
            if first * d_theta > theta[-1]:
                return out
            self._grid_next = first
            self._tail = -integral_at(theta, data, integral, np.array([first * d_theta]))[0]
        last = int(math.floor(theta[-1] / d_theta))
        if last > self._grid_next:
            grid_index = np.arange(self._grid_next + 1, last + 1)
            grid = grid_index * d_theta
            at_grid = np.concatenate([-self._tail[None, :],
                                      integral_at(theta, data, integral, grid)])
            means = np.diff(at_grid, axis=0) / d_theta
            # Seconds from the stream origin: float ns since 1970 would lose 100 ns.
            if self._origin_ns is None:
                self._origin_ns = int(times[0])
            # Time of each bin's upper edge (always inside this chunk's samples).
            edge_times = np.interp(grid, theta, (times - self._origin_ns) * 1e-9)
            self._tail = integral[-1] - at_grid[-1]
            self._grid_next = last
            self._append_bins(grid_index - 1, means, edge_times, out)
        else:
            self._tail = self._tail + integral[-1]
        return out

    def _append_bins(self, index, means, edge_times, out):
        """Add angle bins (index = bin number from angle 0); emit what is complete."""
        spr = self.config.samples_per_rev
        if not self._bins:
            # Start at the next whole revolution so points are key-phasor aligned.
            keep = index >= -(-index[0] // spr) * spr
            means, edge_times = means[keep], edge_times[keep]
            if not means.shape[0]:
                return
            self._offsets = [0, 0]
            self._first_bin = int(index[keep][0])
        self._bins.append(means)
        self._bin_times.append(edge_times)
        bins, bin_times = np.concatenate(self._bins), np.concatenate(self._bin_times)
        cfg = self.config
        width, hop = cfg.revolutions * spr, cfg.hop_revolutions * spr
        point, spectrum = self._offsets
        starts = np.arange(point, bins.shape[0] - width + 1, hop)
        if starts.size:
            out.points.extend(self._points(bins, bin_times, starts, width))
            point = int(starts[-1]) + hop
        width = cfg.spectrum_revolutions * spr
        while spectrum + width <= bins.shape[0]:
            out.spectra.append(self._spectrum(bins[spectrum:spectrum + width],
                                              bin_times[spectrum:spectrum + width]))
            spectrum += width
        drop = min(point, spectrum)
        self._bins, self._bin_times = [bins[drop:]], [bin_times[drop:]]
        self._offsets = [point - drop, spectrum - drop]
        self._first_bin += drop

    def _speed_of(self, bin_times):
        """Mean speed (rpm) over angle bins whose upper edges are at ``bin_times`` (s)."""
        return (bin_times.size - 1) / self.config.samples_per_rev / \
            (bin_times[-1] - bin_times[0]) * 60.0

    def _stamp(self, bin_times):
        """Return the time (ns) of the middle of angle bins with upper edges at ``bin_times``."""
        bin_s = (bin_times[-1] - bin_times[0]) / (bin_times.size - 1)
        middle = 0.5 * (bin_times[0] + bin_times[-1] - bin_s)
        return self._origin_ns + int(round(middle * 1e9))

    def _direction(self, stamp_ns, rpm):
        """Update the smoothed speed rate and return the running direction."""
        last = self._last_point
        self._last_point = (stamp_ns, rpm)
        if last is not None and stamp_ns > last[0]:
            dt = (stamp_ns - last[0]) / NS
            if dt < self.config.max_speed_gap_s:
                rate = (rpm - last[1]) / dt
                alpha = min(1.0, dt / self.config.direction_time_constant_s)
                self._rate_rpm_s += alpha * (rate - self._rate_rpm_s)
            else:
                self._rate_rpm_s = 0.0
        return self._running()

    def _running(self):
        """Return the direction (DIRECTIONS) of the smoothed speed rate."""
        threshold = self.config.direction_rate_rpm_s
        if self._rate_rpm_s > threshold:
            return DIRECTIONS[0]
        if self._rate_rpm_s < -threshold:
            return DIRECTIONS[1]
        return DIRECTIONS[2]

    def _points(self, bins, bin_times, starts, width):
        """
        Return the OrderPoints of the windows of ``width`` angle bins at ``starts``.

        All windows share one projection on the angle of a whole revolution;
        each window's absolute angle (bin ``first_bin + start``) enters as a
        phase factor, so half orders keep their phase from one window to the
        next (a 4-stroke cycle is 2 revolutions).
        """
        spr = self.config.samples_per_rev
        n_ch = bins.shape[1]
        windows = np.lib.stride_tricks.sliding_window_view(bins, width, axis=0)[starts]
        stacked = np.moveaxis(windows, 2, 0).reshape(width, starts.size * n_ch)
        theta = (np.arange(width) + 0.5) * (TWO_PI / spr)
        amps = order_amplitudes(stacked, spr, theta, self.orders, self.config.window)
        amps = amps.reshape(self.orders.size, starts.size, n_ch)
        shift = np.exp(-1j * np.outer(self.orders, (self._first_bin + starts) * (TWO_PI / spr)))
        amps = amps * (shift / self.gain[:, None])[:, :, None]
        points = []
        for k, start in enumerate(starts):
            times = bin_times[start:start + width]
            stamp, rpm = self._stamp(times), self._speed_of(times)
            points.append(OrderPoint(stamp, rpm, self._direction(stamp, rpm), self.orders,
                                     amps[:, k, :], self.angle.phase_reference))
        self.counters['points'] += len(points)
        return points

    def _spectrum(self, bins, bin_times):
        """Return the OrderSpectrum of ``spectrum_revolutions`` revolutions of angle bins."""
        spr = self.config.samples_per_rev
        orders, amplitude, _ = segment_spectra(bins[None], spr, self.config.window)
        keep = orders <= self.config.max_order
        stamp = self._stamp(bin_times)
        self.counters['spectra'] += 1
        gain = boxcar_gain(orders[keep], spr)[:, None]
        return OrderSpectrum(stamp, self._speed_of(bin_times), self._running(), orders[keep],
                             amplitude[0][keep] / gain)


class SpeedBins:
    """
    Log-spaced speed bins (rpm) shared by the bounded accumulators.

    ``low_rpm`` .. ``high_rpm`` split into bins ``width_pct`` percent wide;
    :meth:`index` maps speeds to bin numbers (-1 outside).
    """

    def __init__(self, low_rpm, high_rpm, width_pct):
        """Cover [low_rpm, high_rpm] with bins of ``width_pct`` % of their speed."""
        if not 0 < low_rpm < high_rpm or not width_pct > 0:
            raise ConfigError(f'speed bins {low_rpm:g}..{high_rpm:g} rpm, {width_pct:g} %: '
                              'need 0 < low < high and width > 0')
        self.step = math.log1p(width_pct / 100.0)
        self.low = float(low_rpm)
        self.count = int(math.ceil(math.log(high_rpm / low_rpm) / self.step))
        self.centres_rpm = self.low * np.exp((np.arange(self.count) + 0.5) * self.step)

    def index(self, rpm):
        """Return the bin index of each speed in ``rpm`` (array or float), -1 outside the bins."""
        if isinstance(rpm, float):
            if not rpm > self.low or not math.isfinite(rpm):
                return -1
            i = int(math.log(rpm / self.low) / self.step)
            return i if i < self.count else -1
        with np.errstate(divide='ignore', invalid='ignore'):
            i = np.floor(np.log(np.asarray(rpm, dtype=np.float64) / self.low) / self.step)
        i = np.where(np.isfinite(i), i, -1).astype(np.int64)
        return np.where((i >= 0) & (i < self.count), i, -1)


class OrderTrackStore:
    """
    Order tracks against speed, binned so memory does not grow with bag length.

    Per direction (DIRECTIONS), speed bin, order and channel it keeps the
    point count, the sum of speeds, of the complex amplitudes and of their
    moduli. :meth:`track` returns the mean track of one order and channel.
    """

    def __init__(self, orders, channels, bins):
        """Accumulate ``orders`` (n_orders,) of ``channels`` in SpeedBins ``bins``."""
        self.orders = np.asarray(orders, dtype=np.float64)
        self.channels = tuple(channels)
        self.bins = bins
        shape = (len(DIRECTIONS), bins.count, self.orders.size, len(self.channels))
        self.count = np.zeros(shape[:2] + shape[3:], np.int64)
        self.rpm_sum = np.zeros(shape[:2] + shape[3:])
        self.vector_sum = np.zeros(shape, np.complex128)
        self.modulus_sum = np.zeros(shape)
        self.outside = 0
        self.phase_references = set()

    def add(self, point, channels=None, valid=None):
        """
        Add one OrderPoint.

        ``channels`` names its amplitude columns (default: this store's);
        unknown names are ignored; ``valid`` (n_columns,) bool drops the
        columns of a sensor with bad data at that time.
        """
        self.add_points([point], channels, None if valid is None else np.asarray(valid)[None, :])

    def add_points(self, points, channels=None, valid=None):
        """
        Add OrderPoints ``points`` (list) at once, as :meth:`add` one by one.

        ``channels`` as in :meth:`add`; ``valid`` (n_points, n_columns) bool
        or None. The sums are accumulated in the points' order (np.add.at),
        so they equal those of :meth:`add`.
        """
        if not points:
            return
        names = self.channels if channels is None else tuple(channels)
        columns = [(k, self.channels.index(n)) for k, n in enumerate(names) if n in self.channels]
        bins = np.array([self.bins.index(float(p.speed_rpm)) for p in points], np.int64)
        inside = bins >= 0
        self.outside += int(np.count_nonzero(~inside))
        if not columns or not inside.any():
            return
        src, dst = (np.array(c) for c in zip(*columns))
        keep = np.ones((len(points), src.size), bool) if valid is None \
            else np.asarray(valid, bool)[:, src]
        keep &= inside[:, None]
        d = np.array([DIRECTIONS.index(p.direction) for p in points])[:, None]
        i = bins[:, None]
        amplitude = np.where(keep[:, None, :],
                             np.stack([p.amplitude[:, src] for p in points]), 0.0)
        rpm = np.array([p.speed_rpm for p in points], np.float64)[:, None]
        np.add.at(self.count, (d, i, dst[None, :]), keep.astype(np.int64))
        np.add.at(self.rpm_sum, (d, i, dst[None, :]), np.where(keep, rpm, 0.0))
        index = (d[:, :, None], i[:, :, None], np.arange(self.orders.size)[None, :, None],
                 dst[None, None, :])
        np.add.at(self.vector_sum, index, amplitude)
        np.add.at(self.modulus_sum, index, np.abs(amplitude))
        self.phase_references.update(p.phase_reference for k, p in enumerate(points)
                                     if keep[k].any())

    def track(self, order, channel, directions=DIRECTIONS):
        """
        Return (rpm, amplitude, vector) of one order track, sorted by speed.

        ``amplitude`` (k,) mean peak acceleration m/s^2 per occupied bin;
        ``vector`` (k,) complex mean (phase against the angle reference);
        ``directions`` which passes to merge (e.g. ('run-up',)).
        """
        j = int(np.argmin(np.abs(self.orders - float(order))))
        c = self.channels.index(channel)
        d = [DIRECTIONS.index(x) for x in directions]
        count = self.count[d, :, c].sum(axis=0)
        keep = count > 0
        n = count[keep]
        rpm = self.rpm_sum[d, :, c].sum(axis=0)[keep] / n
        amplitude = self.modulus_sum[d][:, :, j, c].sum(axis=0)[keep] / n
        vector = self.vector_sum[d][:, :, j, c].sum(axis=0)[keep] / n
        return rpm, amplitude, vector


class OrderSpectrumStore:
    """
    Mean order spectra per speed bin (an order map), bounded like OrderTrackStore.

    ``amplitude_sum`` (n_bins, n_orders, n_channels) and ``count`` (n_bins,)
    over all directions; :meth:`mean` gives (rpm (k,), amplitude (k, n_orders,
    n_channels)) of the occupied bins.
    """

    def __init__(self, channels, bins):
        """Accumulate the order spectra of ``channels`` in SpeedBins ``bins``."""
        self.channels = tuple(channels)
        self.bins = bins
        self.orders = None
        self.count = np.zeros(bins.count, np.int64)
        self.amplitude_sum = None

    def add(self, spectrum, channels=None):
        """Add one OrderSpectrum (columns named by ``channels``, default this store's)."""
        i = int(self.bins.index(spectrum.speed_rpm))
        names = self.channels if channels is None else tuple(channels)
        if i < 0 or names != self.channels:
            return
        if self.orders is None:
            self.orders = spectrum.orders
            self.amplitude_sum = np.zeros((self.bins.count,) + spectrum.amplitude.shape)
        if spectrum.amplitude.shape != self.amplitude_sum.shape[1:]:
            return
        self.count[i] += 1
        self.amplitude_sum[i] += spectrum.amplitude

    def mean(self):
        """Return (rpm (k,), amplitude (k, n_orders, n_channels)) of the occupied bins."""
        keep = self.count > 0
        if self.amplitude_sum is None or not keep.any():
            return np.zeros(0), np.zeros((0, 0, len(self.channels)))
        return self.bins.centres_rpm[keep], \
            self.amplitude_sum[keep] / self.count[keep][:, None, None]


def displacement_amplitude(rpm, order, acceleration):
    """
    Return displacement amplitude (m peak) of an order's acceleration (m/s^2 peak).

    ``rpm`` (k,) reference speed; the order's angular frequency is
    order * rpm / RPM_PER_RAD_S.
    """
    omega = float(order) * np.asarray(rpm, dtype=np.float64) / RPM_PER_RAD_S
    return np.asarray(acceleration) / np.maximum(omega, 1e-12) ** 2
