"""
Live vibration against the prediction: DSP + alarm logic in one object (no ROS).

:class:`Comparator` is fed the decoded records in arrival order
(:meth:`Comparator.on_speed`, :meth:`Comparator.on_vibration`,
:meth:`Comparator.on_prediction`) and the clock (:meth:`Comparator.tick`),
all with message time stamps, so a bag replay reproduces the live alarm
history. Each call returns a :class:`ComparatorOutput` with the alarm
events and the spectra, order tracks and peaks for the dashboard. It never
raises on bad data: problems are counted by the SensorHealthMonitor.
"""
from collections import deque
from dataclasses import dataclass, field
import math

import numpy as np
from rotor_monitor.alarms import (
    CriticalSpeedConfig, CriticalSpeedMonitor, FirstOut, ISO_20816_ZONES_MM_S,
    ModelDriftConfig, ModelDriftMonitor, SensorHealthConfig, SensorHealthMonitor,
    SetpointConfig, VibrationLevelMonitor)
from rotor_monitor.dsp import band_rms, order_amplitudes, pick_peaks, SpectrumConfig, \
    StreamingSpectrum
from rotor_monitor.prediction import modes_at, RPM_PER_RAD_S
from rotor_monitor.records import AlarmEvent, LEVEL_NAMES, OverallLevel, STALE

NS = 1_000_000_000


@dataclass(frozen=True)
class ComparatorConfig:
    """
    Settings of the comparator (every monitor's config plus DSP and orders).

    ``reference_shaft`` JointState name of the shaft the critical speeds
    refer to ('' = the first entry); ``orders`` orders tracked besides 1x
    and the prediction's orders; ``level`` vibration setpoints in mm/s RMS;
    ``passing_multiplier`` setpoint multiplier inside a critical margin;
    ``peak_count`` / ``peak_prominence_db`` spectral peak picking;
    ``speed_history_s`` how much speed history order tracking keeps.
    """

    reference_shaft: str = ''
    orders: tuple = ()
    spectrum: SpectrumConfig = SpectrumConfig()
    critical: CriticalSpeedConfig = CriticalSpeedConfig()
    level: SetpointConfig = SetpointConfig(ISO_20816_ZONES_MM_S[1], ISO_20816_ZONES_MM_S[2])
    passing_multiplier: float = 2.0
    drift: ModelDriftConfig = ModelDriftConfig()
    health: SensorHealthConfig = SensorHealthConfig()
    peak_count: int = 8
    peak_prominence_db: float = 6.0
    speed_history_s: float = 10.0


@dataclass
class OrderFrame:
    """
    Order tracks of one spectrum segment.

    ``orders`` (n_orders,); ``amplitude`` (n_orders, n_channels) peak
    acceleration m/s^2; ``phase_deg`` same shape, against the shaft angle
    (NaN without a measured angle); ``speed_rpm`` reference speed.
    """

    stamp_ns: int
    speed_rpm: float
    orders: np.ndarray
    amplitude: np.ndarray
    phase_deg: np.ndarray


@dataclass
class PeakFrame:
    """Measured resonance-candidate peaks of one segment: ``freqs_hz`` (k,), at ``speed_rpm``."""

    stamp_ns: int
    speed_rpm: float
    freqs_hz: np.ndarray


@dataclass
class ComparatorOutput:
    """What one call produced: alarm log entries and data for the views."""

    events: list = field(default_factory=list)
    spectra: list = field(default_factory=list)
    overall: list = field(default_factory=list)
    orders: list = field(default_factory=list)
    peaks: list = field(default_factory=list)
    channels: tuple = ()


class _SpeedTrack:
    """
    Recent reference-shaft speed and a continuous shaft angle.

    The angle integrates the speed (trapezoid, exact for a linear ramp) and,
    where the JointState gives a position, is offset to the measured angle,
    so 1x phase is against the real key phasor.
    """

    def __init__(self, capacity):
        self.t = np.zeros(capacity, np.int64)
        self.omega = np.zeros(capacity)
        self.angle = np.zeros(capacity)
        self.size = 0
        self.offset = 0.0
        self.phase_known = False

    def append(self, stamp_ns, omega, position):
        if self.size == self.t.size:
            keep = self.t.size // 2
            for a in (self.t, self.omega, self.angle):
                a[:keep] = a[self.size - keep:self.size]
            self.size = keep
        angle = 0.0
        if self.size:
            dt = (stamp_ns - self.t[self.size - 1]) / NS
            angle = self.angle[self.size - 1] + 0.5 * (omega + self.omega[self.size - 1]) * dt
        i = self.size
        self.t[i], self.omega[i], self.angle[i] = stamp_ns, omega, angle
        self.size += 1
        if position is not None and math.isfinite(position):
            self.offset = position - angle
            self.phase_known = True

    def reset(self):
        self.size = 0
        self.phase_known = False

    def rpm_at(self, stamp_ns):
        if not self.size:
            return math.nan
        return float(np.interp(stamp_ns, self.t[:self.size], self.omega[:self.size])) \
            * RPM_PER_RAD_S

    def angle_at(self, times_ns):
        """Shaft angle (rad) at ``times_ns`` (n,), quadratic between samples."""
        t, w, a = self.t[:self.size], self.omega[:self.size], self.angle[:self.size]
        k = np.clip(np.searchsorted(t, times_ns, side='right') - 1, 0, self.size - 1)
        k1 = np.minimum(k + 1, self.size - 1)
        span = np.where(k1 > k, (t[k1] - t[k]) / NS, 1.0)
        alpha = np.where(k1 > k, (w[k1] - w[k]) / span, 0.0)
        dt = (times_ns - t[k]) / NS
        return a[k] + w[k] * dt + 0.5 * alpha * dt ** 2 + self.offset


class Comparator:
    """Speed, vibration and prediction in; alarm statuses, events and spectra out."""

    def __init__(self, config=ComparatorConfig(), hardware_id=''):
        """Start with no prediction, no data (every alarm source STALE)."""
        self.config = config
        self.hardware_id = hardware_id
        self.critical = CriticalSpeedMonitor(config.critical)
        self.drift = ModelDriftMonitor(config.drift)
        self.health = SensorHealthMonitor(config.health)
        self.first_out = FirstOut()
        self.levels = {}
        self.prediction = None
        self.channels = ()
        self.log = deque(maxlen=1000)
        self._analyzer = None
        self._speed = _SpeedTrack(4096)
        self._suspect_until = {}
        self._last_levels = {}
        self.speed_rpm = math.nan
        self.blocks_processed = 0
        self.samples_processed = 0

    # -- inputs -----------------------------------------------------------
    def on_prediction(self, prediction):
        """Use a new Prediction (critical speeds, Campbell) from now on."""
        self.prediction = prediction
        self.critical.set_critical_speeds(prediction.critical_speeds)
        self.drift = ModelDriftMonitor(self.config.drift)  # matches of the old modes are void
        return self._finish(ComparatorOutput())

    def on_speed(self, sample):
        """Feed one SpeedSample; returns the events (critical-speed proximity)."""
        out = ComparatorOutput()
        ref = self.config.reference_shaft
        if ref and ref not in sample.names:
            self.health.stream['malformed'] += 1
            return self._finish(out)
        index = sample.names.index(ref) if ref else 0
        if not sample.names or not self.health.check_speed(sample, index):
            return self._finish(out)
        omega = float(sample.velocity_rad_s[index])
        rpm = omega * RPM_PER_RAD_S
        before = self.critical.implausible
        events = self.critical.update(sample.stamp_ns, rpm)
        if self.critical.implausible != before:
            self.health.speed_problem(sample.stamp_ns, 'implausible')
            return self._finish(out)
        position = None if sample.position_rad is None else float(sample.position_rad[index])
        if self._speed.size and sample.stamp_ns - self._speed.t[self._speed.size - 1] > \
                self.config.critical.stale_timeout_s * NS:
            self._speed.reset()
        self._speed.append(sample.stamp_ns, omega, position)
        self.speed_rpm = rpm
        out.events.extend(e for e in events if e.kind != 'level')
        return self._finish(out)

    def on_vibration(self, block):
        """Feed one VibrationBlock; return events, spectra, overall levels, orders, peaks."""
        out = ComparatorOutput()
        check = self.health.check_block(block)
        if check.drop:
            return self._finish(out)
        cfg = self.config
        if check.restart or self._analyzer is None or block.channels != self.channels \
                or self._analyzer.fs != block.sample_rate_hz:
            self._start_stream(block)
        end_ns = block.stamp_ns + block.duration_ns
        hold_ns = int(cfg.spectrum.nperseg * cfg.spectrum.averages * NS / block.sample_rate_hz)
        for name in np.asarray(block.channels)[check.bad]:
            self._suspect_until[str(name)] = end_ns + hold_ns
        frames = self._analyzer.feed(check.samples, block.stamp_ns)
        self.blocks_processed += 1
        self.samples_processed += check.samples.size
        out.spectra = frames
        for frame in frames:
            self._analyse(frame, block.sample_rate_hz, out)
        return self._finish(out)

    def tick(self, now_ns):
        """Advance the clock (node clock, sim time in a replay): staleness of every source."""
        self.health.tick(now_ns)
        out = ComparatorOutput()
        out.events.extend(e for e in self.critical.tick(now_ns) if e.kind != 'level')
        return self._finish(out, now_ns)

    # -- analysis ---------------------------------------------------------
    def _start_stream(self, block):
        """(Re)start the spectra for a new channel set, rate, or after a gap."""
        self.channels = tuple(block.channels)
        self._analyzer = StreamingSpectrum(self.config.spectrum, block.sample_rate_hz,
                                           len(self.channels))
        for name in self.channels:
            if name not in self.levels:
                self.levels[name] = VibrationLevelMonitor(
                    name, self.config.level, self.config.passing_multiplier)

    def _orders(self):
        """Orders tracked: 1x, the prediction's order lines, the configured extras."""
        orders = {1.0, *self.config.orders}
        if self.prediction is not None:
            orders.update(float(o) for o in self.prediction.campbell.orders)
        return np.array(sorted(orders))

    def _analyse(self, frame, fs, out):
        """Overall levels, order tracks, peaks and alarms of one spectrum segment."""
        cfg = self.config
        band = (cfg.spectrum.band_hz[0], min(cfg.spectrum.band_hz[1], 0.5 * fs))
        acc = band_rms(frame.freqs_hz, frame.psd, band, 'acceleration')
        vel_mm_s = band_rms(frame.freqs_hz, frame.psd, band, 'velocity') * 1e3
        fresh = self._speed.size and abs(
            frame.stamp_ns - self._speed.t[self._speed.size - 1]) <= \
            cfg.critical.stale_timeout_s * NS
        rpm = self._speed.rpm_at(frame.stamp_ns) if fresh else math.nan
        amp_1x = np.full(len(self.channels), math.nan)
        phase_1x = np.full(len(self.channels), math.nan)
        if rpm > 0:
            orders = self._orders()
            times = frame.start_ns + np.arange(frame.segment.shape[0]) * (NS / fs)
            theta = self._speed.angle_at(times)
            amps = order_amplitudes(frame.segment, fs, theta, orders, cfg.spectrum.window)
            phase = np.degrees(np.angle(amps)) if self._speed.phase_known \
                else np.full(amps.shape, math.nan)
            out.orders.append(OrderFrame(frame.stamp_ns, rpm, orders, np.abs(amps), phase))
            one = int(np.argmin(np.abs(orders - 1.0)))
            omega = rpm / RPM_PER_RAD_S
            amp_1x = np.abs(amps[one]) / omega * 1e3
            phase_1x = phase[one]
        passing = self.critical.passing
        good = []
        overall = []
        for i, name in enumerate(self.channels):
            suspect = frame.stamp_ns <= self._suspect_until.get(name, -1)
            monitor = self.levels[name]
            if not suspect:
                good.append(i)
                monitor.update(float(vel_mm_s[i]), frame.stamp_ns, passing)
            overall.append(OverallLevel(name, frame.stamp_ns, float(vel_mm_s[i]), float(acc[i]),
                                        float(amp_1x[i]), float(phase_1x[i]), rpm,
                                        monitor.alarm.level))
        out.overall.append(overall)
        if good and rpm > 0 and self.prediction is not None:
            psd = frame.psd[:, good]
            norm = np.median(psd[1:], axis=0)
            spectrum = np.mean(psd / np.where(norm > 0, norm, 1.0), axis=1)
            peaks, _ = pick_peaks(frame.freqs_hz, spectrum, cfg.peak_count,
                                  cfg.peak_prominence_db, band)
            out.peaks.append(PeakFrame(frame.stamp_ns, rpm, peaks))
            self.drift.update(frame.stamp_ns, peaks, modes_at(self.prediction, rpm),
                              self._orders() * rpm / 60.0)

    # -- outputs ----------------------------------------------------------
    def statuses(self):
        """Return every AlarmStatus: critical speed, levels per sensor, drift, sensor health."""
        statuses = [self.critical.status()]
        statuses += [self.levels[name].status() for name in self.channels if name in self.levels]
        statuses.append(self.drift.status())
        statuses += self.health.statuses(self.channels)
        self.first_out.update(statuses)
        return self.first_out.mark(statuses)

    def _finish(self, out, stamp_ns=None):
        """Add level-change events since the last call and log every event."""
        statuses = self.statuses()
        if stamp_ns is None:
            stamp_ns = self.health.now_ns or 0
        for s in statuses:
            if self._last_levels.get(s.source, None) != s.level:
                if s.source in self._last_levels or s.level != STALE:
                    out.events.append(AlarmEvent(stamp_ns, s.source, s.level, 'level',
                                                 f'{LEVEL_NAMES[s.level]}: {s.message}'))
                self._last_levels[s.source] = s.level
        out.events.sort(key=lambda e: e.stamp_ns)
        self.log.extend(out.events)
        out.channels = self.channels
        return out

    def level_key(self):
        """Return (source, level) pairs; publish the alarms when this changes."""
        return tuple(sorted(self._last_levels.items()))
