"""
Computed order tracking: vibration resampled to the shaft-angle domain (no ROS).

The shaft angle is that of the reference shaft's speed samples
(:class:`~rotor_monitor.analysis.shaft_angle.ShaftAngle`); the vibration is
resampled on it by bin means over a uniform angle grid of ``samples_per_rev``
bins per revolution (:mod:`rotor_monitor.analysis.angle_resampling`, whose
box-car response is divided out of every order amplitude). The stores that
accumulate the results of a whole bag are in
:mod:`rotor_monitor.analysis.order_store`.

Order amplitudes are complex peak accelerations (m/s^2) with the phase
convention of :func:`rotor_monitor.analysis.dsp.order_amplitudes` (a signal
A cos(order * theta + phi) reads A exp(j phi)); with a rectangular window
over a whole number of revolutions exact orders are orthogonal (no leakage
between 0.5x, 1x, 1.5x ...). Processing is block by block with bounded state:
a vibration block is held only until speed samples cover it.
"""
from collections.abc import Iterable
from dataclasses import dataclass, field
import math

import numpy as np
from rotor_model.errors import ConfigError
from rotor_model.units import NS, RPM_PER_RAD_S
from rotor_monitor.analysis.angle_resampling import angle_integral, boxcar_gain, integral_at
from rotor_monitor.analysis.dsp import order_amplitudes, segment_spectra
from rotor_monitor.analysis.shaft_angle import ShaftAngle, TWO_PI
from rotor_monitor.records import SpeedSample, VibrationBlock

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

    def __post_init__(self) -> None:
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
    def max_order(self) -> float:
        """Return the highest order the angle sampling resolves (samples_per_rev / 4)."""
        return self.samples_per_rev / 4.0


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

    points: list[OrderPoint] = field(default_factory=list)
    spectra: list[OrderSpectrum] = field(default_factory=list)


class OrderTracker:
    """
    Streaming computed order tracking of one multi-channel vibration stream.

    Feed speed samples (:meth:`on_speed`) and vibration blocks
    (:meth:`on_vibration`) in arrival order; each call returns an
    OrderTrackerOutput. ``orders`` (n_orders,) the tracked orders;
    ``reference_shaft`` the JointState name ('' = first entry);
    ``min_chunk`` pending samples a speed sample waits for before it
    resamples; ``resample_samples`` pending samples a vibration block
    waits for (0: every block resamples, the live latency; an offline
    caller sets more, fewer and larger resampling calls, and ends with
    :meth:`flush`). State is bounded: time samples wait only until the
    speed covers them (and up to ``resample_samples``), the angle buffer
    holds at most one order spectrum.
    """

    # Time-domain state, set by _restart_stream: pending samples not yet covered by speed,
    # their count, the stamp (ns) of the first one (0 while none) and the expected stamp of
    # the next block.
    _pending: list[np.ndarray]
    _pending_n: int
    _pending_start: int
    _next_ns: int | None

    def __init__(self, orders: Iterable[float],
                 config: OrderTrackingConfig = OrderTrackingConfig(),
                 reference_shaft: str = '') -> None:
        """Track ``orders`` with ``config``."""
        self.config = config
        given = [float(o) for o in orders]
        self.orders = np.asarray(sorted(given), dtype=np.float64)
        if not self.orders.size or np.any(self.orders <= 0):
            raise ConfigError(f'orders={given}: need at least one order > 0')
        if self.orders[-1] > config.max_order:
            raise ConfigError(f'order {self.orders[-1]:g} above max_order {config.max_order:g} '
                              f'of samples_per_rev={config.samples_per_rev}')
        self.reference_shaft = reference_shaft
        self.min_chunk = 2048
        self.resample_samples = 0
        self.angle = ShaftAngle(config.max_speed_gap_s)
        self.gain = boxcar_gain(self.orders, config.samples_per_rev)
        self.channels: tuple[str, ...] = ()
        self.fs = math.nan
        self.counters = {'points': 0, 'spectra': 0, 'restarts': 0, 'dropped_samples': 0}
        self._rate_rpm_s = 0.0
        self._last_point: tuple[int, float] | None = None
        self._offsets_ns: tuple[float, np.ndarray] | None = None  # (rate Hz, offsets ns)
        # The order amplitudes of a point window are linear in its angle bins: their matrix
        # (real and imaginary part, (n_orders, width)) once, from the identity.
        width = config.revolutions * config.samples_per_rev
        self._window_rows = np.arange(width)[:, None]
        projection = order_amplitudes(np.eye(width), config.samples_per_rev,
                                      (np.arange(width) + 0.5) * (TWO_PI / config.samples_per_rev),
                                      self.orders, config.window)
        self._projection = (np.ascontiguousarray(projection.real),
                            np.ascontiguousarray(projection.imag))
        self._spectrum_axis: tuple[np.ndarray, np.ndarray] | None = None  # (orders, gain)
        # What a speed sample resampled (resample_samples > 0), for the next call's output.
        self._held = OrderTrackerOutput()
        # Speed coverage (ns) at the last vibration block: what a later resampling may take.
        self._cover_ns: int | None = None
        self._restart_stream()

    # -- inputs -----------------------------------------------------------
    def on_speed(self, sample: SpeedSample) -> OrderTrackerOutput:
        """Feed one SpeedSample (reference shaft chosen by name)."""
        if not math.isfinite(self.record_speed(sample)):
            return OrderTrackerOutput()
        # Resample in chunks, not per speed sample: the per-call cost dominates small chunks.
        out = self._take_held()
        if self._pending_n and (sample.stamp_ns - self._pending_start) * self.fs >= \
                self.min_chunk * NS:
            self._advance(out, self.angle.end_ns)
        return out

    def record_speed(self, sample: SpeedSample) -> float:
        """
        Record one SpeedSample's reference shaft angle; return its speed (rad/s).

        As :meth:`on_speed` without resampling (nothing to emit): what an
        offline caller uses, whose vibration blocks resample what the speed
        covers by then. NaN (nothing recorded) without the reference shaft,
        the non-finite speed itself (nothing recorded) for one.
        """
        names = sample.names
        ref = self.reference_shaft
        if not names or (ref and ref not in names):
            return math.nan
        i = names.index(ref) if ref else 0
        omega = float(sample.velocity_rad_s[i])
        if not math.isfinite(omega):
            return omega
        position = math.nan if sample.position_rad is None else float(sample.position_rad[i])
        angle, last_ns = self.angle, self.angle.end_ns
        if self.resample_samples and self._pending_n and last_ns is not None and (
                angle.size == angle.t.size or sample.stamp_ns - last_ns > angle.max_gap_ns):
            # The record would forget (full: its older half) or restart (gap) the speed the
            # pending samples need: resample them first.
            self._advance(self._held, self._cover_ns)
        if angle.append(int(sample.stamp_ns), omega, position):
            self._restart_angle()
        return omega

    def on_vibration(self, block: VibrationBlock) -> OrderTrackerOutput:
        """Feed one VibrationBlock; a gap or a channel/rate change restarts the stream."""
        n = block.samples.shape[0]
        if not n:
            return OrderTrackerOutput()
        fs = float(block.sample_rate_hz)
        out = self._take_held()
        new_stream = tuple(block.channels) != self.channels or fs != self.fs
        if new_stream or (self._next_ns is not None and
                          abs(block.stamp_ns - self._next_ns) > 1.5 * NS / fs):
            if self._pending_n and self.resample_samples:
                self._advance(out, self._cover_ns)  # what the last block had covered first
            self.channels, self.fs = tuple(block.channels), fs
            self._restart_stream()
        samples = np.array(block.samples, dtype=np.float64)
        bad = ~np.isfinite(samples)
        if bad.any():
            samples[bad] = 0.0
        if not self._pending_n:
            self._pending_start = int(block.stamp_ns)
        self._pending.append(samples)
        self._pending_n += n
        self._next_ns = int(block.stamp_ns) + int(round(n * NS / fs))
        limit = int(fs * 2 * self.config.max_speed_gap_s)
        # A block resamples what the speed covers by its arrival, now or (resample_samples)
        # in a later call: the same samples.
        self._cover_ns = self.angle.end_ns
        if self._pending_n >= min(self.resample_samples, limit - n):
            self._advance(out, self._cover_ns)
        if self._pending_n > limit:
            # No speed for this long: the samples can never be tracked; keep memory bounded.
            data = np.concatenate(self._pending)
            excess = self._pending_n - limit
            self._pending, self._pending_n = [data[excess:]], limit
            self._pending_start += int(round(excess * NS / fs))
            self.counters['dropped_samples'] += excess
        return out

    def flush(self) -> OrderTrackerOutput:
        """Resample the pending samples the speed covered at the last block (end of a bag)."""
        out = self._take_held()
        self._advance(out, self._cover_ns)
        return out

    # -- state ------------------------------------------------------------
    def _take_held(self):
        """Return what speed samples resampled since the last call (a fresh output)."""
        held, self._held = self._held, OrderTrackerOutput()
        return held

    def _restart_stream(self):
        """Drop time and angle samples (new stream, gap or channel change)."""
        self._pending, self._pending_n, self._pending_start = [], 0, 0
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

    def _take_covered(self, until_ns):
        """Pop the pending samples the speed covers up to ``until_ns``: (times_ns, samples)."""
        if not self._pending_n or not self.angle.size or until_ns is None:
            return None
        dt = NS / self.fs
        start = self._pending_start
        times = start + self._sample_offsets(self._pending_n)
        data = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        early = int(np.searchsorted(times, self.angle.start_ns, side='left'))
        covered = int(np.searchsorted(times, min(until_ns, self.angle.end_ns), side='right'))
        self.counters['dropped_samples'] += early
        if covered >= self._pending_n:
            self._pending, self._pending_n, self._pending_start = [], 0, 0
        else:
            self._pending = [data[covered:]]
            self._pending_n -= covered
            self._pending_start = start + int(round(covered * dt))
        if covered <= early:
            return None
        return times[early:covered], data[early:covered]

    def _sample_offsets(self, n):
        """Return the times (ns, int64 (n,)) of n samples after the first at the current rate."""
        offsets = self._offsets_ns
        if offsets is None or offsets[0] != self.fs or offsets[1].size < n:
            size = max(n, 2 * (offsets[1].size if offsets is not None else 0), 8192)
            offsets = (self.fs, np.round(np.arange(size) * (NS / self.fs)).astype(np.int64))
            self._offsets_ns = offsets
        return offsets[1][:n]

    def _advance(self, out, until_ns):
        """Resample what the speed covers up to ``until_ns``; add points and spectra to ``out``."""
        taken = self._take_covered(until_ns)
        if taken is None:
            return
        times, data = taken
        theta = self.angle.angle_at(times)
        # The speed at the samples is linear between speed samples: when every kept speed
        # sample is clearly fast enough (slack for rounding), so are the samples.
        fast = float(self.angle.omega[:self.angle.size].min()) * RPM_PER_RAD_S > \
            self.config.min_speed_rpm * (1.0 + 1e-9)
        slow = None if fast else \
            self.angle.omega_at(times) * RPM_PER_RAD_S < self.config.min_speed_rpm
        self.angle.trim(int(times[-1]))
        if slow is not None and np.any(slow):
            # Track the part before the first slow sample and after the last one; restart the
            # angle grid between.
            slow_at = np.flatnonzero(slow)
            first, last = int(slow_at[0]), int(slow_at[-1])
            if first:
                self._resample(times[:first], data[:first], theta[:first], out)
            self._restart_angle()
            times, data, theta = times[last + 1:], data[last + 1:], theta[last + 1:]
            if times.size < 2:
                return
        self._resample(times, data, theta, out)

    def _resample(self, times, data, theta, out):
        """Resample covered samples (times ns, data, theta rad) after the carried one."""
        if self._carry is not None:
            times = np.concatenate([[self._carry[0]], times])
            theta = np.concatenate([[self._carry[1]], theta])
            data = np.concatenate([self._carry[2][None, :], data])
        self._carry = (times[-1], theta[-1], data[-1].copy())
        if theta.size < 2 or not np.all(np.diff(theta) > 0):
            return
        d_theta = TWO_PI / self.config.samples_per_rev
        integral = angle_integral(theta, data)
        if self._grid_next is None:
            # First grid point of a stream: the integral there starts the differences.
            first = int(math.ceil(theta[0] / d_theta))
            if first * d_theta > theta[-1]:
                return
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
        count = (bins.shape[0] - spectrum) // width
        if count > 0:
            end = spectrum + count * width
            out.spectra.extend(self._spectra(bins[spectrum:end], bin_times[spectrum:end], count))
            spectrum = end
        drop = min(point, spectrum)
        self._bins, self._bin_times = [bins[drop:]], [bin_times[drop:]]
        self._offsets = [point - drop, spectrum - drop]
        self._first_bin += drop

    def _speeds(self, first, last, n):
        """Return the mean speeds (rpm, (k,)) of windows of ``n`` bins, edges first..last (s)."""
        return (n - 1) / self.config.samples_per_rev / (last - first) * 60.0

    def _stamps(self, first, last, n):
        """Return the middle times (ns, int64 (k,)) of windows of ``n`` bins (as _speeds)."""
        bin_s = (last - first) / (n - 1)
        middle = 0.5 * (first + last - bin_s)
        return self._origin_ns + np.rint(middle * 1e9).astype(np.int64)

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
        real, imag = self._projection
        # (width, n_windows, n_channels): one column per window and channel, one matrix product.
        stacked = np.take(bins, starts + self._window_rows, axis=0).reshape(width, -1)
        amps = np.empty((self.orders.size, stacked.shape[1]), np.complex128)
        amps.real, amps.imag = real @ stacked, imag @ stacked
        amps = amps.reshape(self.orders.size, starts.size, n_ch)
        shift = np.exp(-1j * np.outer(self.orders, (self._first_bin + starts) * (TWO_PI / spr)))
        amps = amps * (shift / self.gain[:, None])[:, :, None]
        first, last = bin_times[starts], bin_times[starts + (width - 1)]
        stamps = self._stamps(first, last, width).tolist()
        speeds = self._speeds(first, last, width).tolist()
        reference = self.angle.phase_reference
        points = [OrderPoint(stamp, rpm, self._direction(stamp, rpm), self.orders,
                             amps[:, k, :], reference)
                  for k, (stamp, rpm) in enumerate(zip(stamps, speeds))]
        self.counters['points'] += len(points)
        return points

    def _spectra(self, bins, bin_times, count):
        """Return the OrderSpectra of ``count`` consecutive spectra's angle bins (in one FFT)."""
        spr = self.config.samples_per_rev
        width = bins.shape[0] // count
        orders, amplitude, _ = segment_spectra(bins.reshape(count, width, bins.shape[1]), spr,
                                               self.config.window)
        if self._spectrum_axis is None:
            kept = int(np.count_nonzero(orders <= self.config.max_order))
            axis = orders[:kept].copy()
            axis.setflags(write=False)  # shared by every OrderSpectrum
            self._spectrum_axis = (axis, boxcar_gain(axis, spr)[:, None])
        axis, gain = self._spectrum_axis
        amplitude = amplitude[:, :axis.size] / gain
        edges = bin_times.reshape(count, width)
        stamps = self._stamps(edges[:, 0], edges[:, -1], width).tolist()
        speeds = self._speeds(edges[:, 0], edges[:, -1], width).tolist()
        direction = self._running()
        self.counters['spectra'] += count
        return [OrderSpectrum(stamp, rpm, direction, axis, amplitude[k])
                for k, (stamp, rpm) in enumerate(zip(stamps, speeds))]
