"""
Live vibration against the prediction: DSP + alarm logic in one object (no ROS).

:class:`Comparator` is fed the decoded records in arrival order
(:meth:`Comparator.on_speed`, :meth:`Comparator.on_vibration`,
:meth:`Comparator.on_prediction`) and the clock (:meth:`Comparator.tick`),
all with message time stamps, so a bag replay reproduces the live alarm
history. Each call returns a :class:`ComparatorOutput` with the alarm
events and the spectra, order tracks and peaks for the dashboard. It never
raises on bad data: problems are counted by the SensorHealthMonitor, and a
record stamped far from the clock is rejected by a
:class:`~rotor_monitor.ingest.stamp_window.StampWindow` before any monitor sees
it (``ComparatorOutput.rejected`` says why), so one bogus stamp cannot move
the monitors' time.

Every call compares only the alarm levels; a status with its operator text
is formatted when a level changes (for the event) or when
:meth:`Comparator.statuses` is asked (the node's publisher), so a 100 Hz
tach costs little. The shaft angle for the 1x phase is the order tracker's
:class:`~rotor_monitor.analysis.shaft_angle.ShaftAngle` (restarted after a speed
gap longer than the stale timeout).
"""
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
from rotor_model.units import NS, RPM_PER_RAD_S
from rotor_monitor.alarms import (
    AlertDangerAlarm,
    CriticalSpeedConfig,
    CriticalSpeedMonitor,
    FirstOut,
    ISO_20816_ZONES_MM_S,
    ModelDriftConfig,
    ModelDriftMonitor,
    SensorHealthConfig,
    SensorHealthMonitor,
    SetpointConfig,
    VibrationLevelMonitor,
)
from rotor_monitor.analysis.comparator_output import ComparatorOutput, OrderFrame, PeakFrame
from rotor_monitor.analysis.dsp import (
    band_weights,
    order_amplitudes,
    pick_peaks_each,
    SpectrumConfig,
    SpectrumFrame,
    StreamingSpectrum,
)
from rotor_monitor.analysis.prediction import ModeTable
from rotor_monitor.analysis.shaft_angle import ShaftAngle
from rotor_monitor.ingest.stamp_window import StampWindow, StampWindowConfig
from rotor_monitor.records import (
    AlarmEvent,
    AlarmLevel,
    AlarmStatus,
    LEVEL_NAMES,
    OverallLevel,
    Prediction,
    SpeedSample,
    STALE,
    VibrationBlock,
)
from rotor_monitor.ros.messages import TOPIC_SPEED, TOPIC_VIBRATION

# Vibration channels one comparator keeps monitors for: a flood of blocks with ever new
# channel names must not grow its memory.
MAX_CHANNELS = 256


@dataclass(frozen=True)
class ComparatorConfig:
    """
    Settings of the comparator (every monitor's config plus DSP and orders).

    ``reference_shaft`` JointState name of the shaft the critical speeds
    refer to ('' = the first entry); ``orders`` orders tracked besides 1x
    and the prediction's orders; ``level`` vibration setpoints in mm/s RMS;
    ``passing_multiplier`` setpoint multiplier inside a critical margin;
    ``peak_count`` / ``peak_prominence_db`` spectral peak picking;
    ``speed_history_s`` how much speed history order tracking keeps;
    ``order_tracks`` compute the order amplitudes of every segment (the
    OrderFrame outputs and the 1x amplitude and phase of the overall
    levels). No alarm uses them: the offline replay computes them only for
    its .rrd and tracks orders in the shaft-angle domain for the report;
    ``stamps`` the plausible distance of a record's stamp from the clock.
    """

    reference_shaft: str = ''
    orders: tuple[float, ...] = ()
    spectrum: SpectrumConfig = SpectrumConfig()
    critical: CriticalSpeedConfig = CriticalSpeedConfig()
    level: SetpointConfig = SetpointConfig(ISO_20816_ZONES_MM_S[1], ISO_20816_ZONES_MM_S[2])
    passing_multiplier: float = 2.0
    drift: ModelDriftConfig = ModelDriftConfig()
    health: SensorHealthConfig = SensorHealthConfig()
    peak_count: int = 8
    peak_prominence_db: float = 6.0
    speed_history_s: float = 10.0
    order_tracks: bool = True
    stamps: StampWindowConfig = StampWindowConfig()


def _row_median(values: np.ndarray) -> np.ndarray:
    """
    Return the median of each row of ``values`` (n_rows, n), as np.median(axis=1).

    ``values`` is scratch, partitioned in place: one np.partition along
    contiguous rows (the upper middle) and the maximum below it. np.median's
    overhead, a copy, and a two-index partition cost several times more on a
    spectrum.
    """
    n = values.shape[1]
    mid = n // 2
    values.partition(mid, axis=1)
    if n % 2:
        return values[:, mid]
    return 0.5 * (values[:, mid] + values[:, :mid].max(axis=1))


class Comparator:
    """Speed, vibration and prediction in; alarm statuses, events and spectra out."""

    def __init__(self, config: ComparatorConfig = ComparatorConfig(),
                 hardware_id: str = '') -> None:
        """Start with no prediction, no data (every alarm source STALE)."""
        self.config = config
        self.hardware_id = hardware_id
        self.critical = CriticalSpeedMonitor(config.critical)
        self.drift = ModelDriftMonitor(config.drift)
        self.health = SensorHealthMonitor(config.health)
        self.stamps = StampWindow(config.stamps)
        self.first_out = FirstOut()
        self.levels: dict[str, VibrationLevelMonitor] = {}
        self.prediction: Prediction | None = None
        self._modes: ModeTable | None = None
        self._tracked_orders: np.ndarray | None = None
        # (grid size, second grid frequency, band) -> band_weights, the last one asked for
        self._weights: tuple[tuple[int, float, tuple[float, float]], np.ndarray] | None = None
        self.channels: tuple[str, ...] = ()
        self._level_alarms: list[tuple[str, AlertDangerAlarm]] = []
        self.log: deque[AlarmEvent] = deque(maxlen=1000)
        self._analyzer: StreamingSpectrum | None = None
        # 1x phase is against the tach angle where the JointState carries one.
        self._speed = ShaftAngle(config.critical.stale_timeout_s, capacity=4096)
        self._suspect_until: dict[str, int] = {}
        self._last_levels: dict[str, int] = {}
        self._last_pairs: list[tuple[str, int]] | None = None
        # The critical-speed level and the health levels list of the last output (see _finish).
        self._last_critical: AlarmLevel | None = None
        self._last_health: list[tuple[str, AlarmLevel]] | None = None
        self.speed_rpm = math.nan
        self.blocks_processed = 0
        self.samples_processed = 0

    # -- inputs -----------------------------------------------------------
    def on_prediction(self, prediction: Prediction) -> ComparatorOutput:
        """Use a new Prediction (critical speeds, Campbell) from now on."""
        self.prediction = prediction
        self._modes = ModeTable(prediction)
        self._tracked_orders = None
        self.critical.set_critical_speeds(prediction.critical_speeds)
        self.drift = ModelDriftMonitor(self.config.drift)  # matches of the old modes are void
        return self._finish(ComparatorOutput())

    def on_speed(self, sample: SpeedSample) -> ComparatorOutput:
        """Feed one SpeedSample; returns the events (critical-speed proximity)."""
        out = ComparatorOutput()
        names, stamp_ns = sample.names, sample.stamp_ns
        ref = self.config.reference_shaft
        if ref and ref not in names or not names:
            self.health.stream_problem('malformed')
            out.rejected = 'malformed'
            return self._finish(out)
        rejected = self.stamps.check(TOPIC_SPEED, stamp_ns)
        if rejected:
            out.rejected = rejected
            return self._finish(out)
        index = names.index(ref) if ref else 0
        rejected = self.health.check_speed(sample, index)
        if rejected:
            out.rejected = rejected
            return self._finish(out)
        omega = float(sample.velocity_rad_s[index])
        rpm = omega * RPM_PER_RAD_S
        critical = self.critical
        before = critical.implausible
        events = critical.update(stamp_ns, rpm)
        if critical.implausible != before:
            self.health.speed_problem(stamp_ns, 'implausible')
            out.rejected = 'implausible'
            return self._finish(out)
        position = sample.position_rad
        self._speed.append(stamp_ns, omega, None if position is None else float(position[index]))
        self.speed_rpm = rpm
        if events:
            out.events.extend(e for e in events if e.kind != 'level')
        return self._finish(out, speed_only=True)

    def on_speed_run(self, samples: Sequence[SpeedSample]) -> int:
        """
        Feed the first SpeedSamples of a run for which :meth:`on_speed` gives no output.

        Returns how many were taken, as on_speed one by one would (no
        event, no rejection, no level change); feed the next one to
        on_speed. The common run between two clock ticks: in-order, finite,
        plausible speeds from a fresh tach that cross no band edge.
        """
        ref = self.config.reference_shaft
        names = samples[0].names
        if ref and ref not in names or not names or self._last_critical != self.critical.level:
            return 0
        n = next((i for i, s in enumerate(samples) if s.names is not names and s.names != names),
                 len(samples))
        index = names.index(ref) if ref else 0
        stamps = [s.stamp_ns for s in samples[:n]]
        omegas = [float(s.velocity_rad_s[index]) for s in samples[:n]]
        health = self.health
        if self._last_health is not health.levels(self.channels):
            return 0
        n = min(self.stamps.accepted(stamps), health.fresh_speeds(stamps, omegas, self.channels))
        rpms = [omega * RPM_PER_RAD_S for omega in omegas[:n]]
        n = self.critical.quiet_run(stamps[:n], rpms) if n else 0
        if not n:
            return 0
        self.stamps.take(stamps[:n])
        health.take_speeds(stamps[:n])
        append = self._speed.append
        for sample, stamp_ns, omega in zip(samples[:n], stamps, omegas):
            position = sample.position_rad
            append(stamp_ns, omega, None if position is None else float(position[index]))
        self.speed_rpm = rpms[n - 1]
        return n

    def on_vibration(self, block: VibrationBlock) -> ComparatorOutput:
        """Feed one VibrationBlock; return events, spectra, overall levels, orders, peaks."""
        out = ComparatorOutput()
        if len(self.levels) + sum(name not in self.levels for name in block.channels) > \
                MAX_CHANNELS:
            out.rejected = 'channel_limit'
            return self._finish(out)
        out.rejected = self.stamps.check(TOPIC_VIBRATION, block.stamp_ns)
        if out.rejected:
            return self._finish(out)
        check = self.health.check_block(block)
        if check.drop or check.samples is None:  # a dropped block carries no samples
            out.rejected = 'time_backwards'
            return self._finish(out)
        cfg = self.config
        analyzer = self._analyzer
        if check.restart or analyzer is None or block.channels != self.channels \
                or analyzer.fs != block.sample_rate_hz:
            analyzer = self._start_stream(block)
        end_ns = block.stamp_ns + block.duration_ns
        hold_ns = int(cfg.spectrum.nperseg * cfg.spectrum.averages * NS / block.sample_rate_hz)
        for name, bad in zip(block.channels, check.bad.tolist()):
            if bad:
                self._suspect_until[name] = end_ns + hold_ns
        frames = analyzer.feed(check.samples, block.stamp_ns)
        self.blocks_processed += 1
        self.samples_processed += check.samples.size
        out.spectra = frames
        if frames:
            self._analyse(frames, block.sample_rate_hz, out)
        return self._finish(out)

    def tick(self, now_ns: int) -> ComparatorOutput:
        """Advance the clock (node clock, sim time in a replay): staleness of every source."""
        self.health.tick(now_ns)
        self.stamps.tick(now_ns)
        out = ComparatorOutput()
        out.events.extend(e for e in self.critical.tick(now_ns) if e.kind != 'level')
        return self._finish(out, now_ns, speed_only=True)

    # -- analysis ---------------------------------------------------------
    def _start_stream(self, block: VibrationBlock) -> StreamingSpectrum:
        """(Re)start the spectra for a new channel set, rate, or after a gap; return them."""
        self.channels = tuple(block.channels)
        self._analyzer = StreamingSpectrum(self.config.spectrum, block.sample_rate_hz,
                                           len(self.channels))
        for name in self.channels:
            if name not in self.levels:
                self.levels[name] = VibrationLevelMonitor(
                    name, self.config.level, self.config.passing_multiplier)
        # (source, alarm) of the current channels in statuses() order, read on every output.
        self._level_alarms = [(self.levels[name].source, self.levels[name].alarm)
                              for name in self.channels]
        return self._analyzer

    def _orders(self) -> np.ndarray:
        """Orders tracked (n_orders,): 1x, the prediction's order lines, the configured extras."""
        if self._tracked_orders is None:
            orders = {1.0, *self.config.orders}
            if self.prediction is not None:
                orders.update(float(o) for o in self.prediction.campbell.orders)
            self._tracked_orders = np.array(sorted(orders))
            self._tracked_orders.setflags(write=False)
        return self._tracked_orders

    def _band_weights(self, freqs_hz: np.ndarray, band: tuple[float, float]) -> np.ndarray:
        """Return the overall-level weights (2, n_freq) of this grid and band (kept)."""
        key = (freqs_hz.size, float(freqs_hz[1]), band)
        if self._weights is None or self._weights[0] != key:
            self._weights = (key, band_weights(freqs_hz, band))
        return self._weights[1]

    def order_frame(self, frame: SpectrumFrame, sample_rate_hz: float) -> OrderFrame | None:
        """
        Return the order tracks of a segment just analysed (None without a fresh speed > 0).

        What :meth:`on_vibration` adds to ``orders`` for each segment with
        ``order_tracks``, for one ``frame`` of its output on demand (the
        replay's dashboard shows one segment of a block): the shaft angle
        is the one held now, so ask before the next speed sample.
        """
        rpm = self._rpm_at(frame.stamp_ns)
        return self._order_frame(frame, sample_rate_hz, rpm) if rpm > 0 else None

    def _rpm_at(self, stamp_ns: int) -> float:
        """Return the reference speed (rpm) at ``stamp_ns``, NaN without a fresh speed sample."""
        end_ns = self._speed.end_ns
        fresh = end_ns is not None and abs(stamp_ns - end_ns) <= \
            self.config.critical.stale_timeout_s * NS
        return float(self._speed.omega_at(np.asarray(stamp_ns))) * RPM_PER_RAD_S \
            if fresh else math.nan

    def _order_frame(self, frame: SpectrumFrame, fs: float, rpm: float) -> OrderFrame:
        """Return the OrderFrame of ``frame`` (``fs`` Hz) at ``rpm`` from the shaft angle."""
        orders = self._orders()
        times = frame.start_ns + np.arange(frame.segment.shape[0]) * (NS / fs)
        amps = order_amplitudes(frame.segment, fs, self._speed.angle_at(times), orders,
                                self.config.spectrum.window)
        phase = np.degrees(np.angle(amps)) if self._speed.phase_reference == 'tach' \
            else np.full(amps.shape, math.nan)
        return OrderFrame(frame.stamp_ns, rpm, orders, np.abs(amps), phase)

    def _analyse(self, frames: list[SpectrumFrame], fs: float, out: ComparatorOutput) -> None:
        """
        Overall levels, order tracks, peaks and alarms of one block's spectrum segments.

        ``frames`` (one analyser's, one grid) in time order. Their levels go
        to the level monitors segment by segment; then the peaks of the
        segments with a speed and a good channel are picked together (one
        median, one peak search) and go to the drift monitor in time order:
        the two kinds of monitor share no state.
        """
        cfg = self.config
        band = (cfg.spectrum.band_hz[0], min(cfg.spectrum.band_hz[1], 0.5 * fs))
        weights = self._band_weights(frames[0].freqs_hz, band)
        passing = self.critical.passing
        picked: list[tuple[SpectrumFrame, float, list[int]]] = []
        for frame in frames:
            acc, velocity = np.sqrt(weights @ frame.psd)
            vel_mm_s = velocity * 1e3
            rpm = self._rpm_at(frame.stamp_ns)
            amp_1x = phase_1x = (math.nan,) * len(self.channels)
            if rpm > 0 and cfg.order_tracks:
                track = self._order_frame(frame, fs, rpm)
                out.orders.append(track)
                one = int(np.argmin(np.abs(track.orders - 1.0)))
                omega = rpm / RPM_PER_RAD_S
                amp_1x = (track.amplitude[one] / omega * 1e3).tolist()
                phase_1x = track.phase_deg[one].tolist()
            good = []
            overall = []
            columns = zip(self.channels, vel_mm_s.tolist(), acc.tolist(), amp_1x, phase_1x)
            for i, (name, vel, a, amp, ph) in enumerate(columns):
                suspect = frame.stamp_ns <= self._suspect_until.get(name, -1)
                monitor = self.levels[name]
                if not suspect:
                    good.append(i)
                    monitor.update(vel, frame.stamp_ns, passing)
                overall.append(OverallLevel(name, frame.stamp_ns, vel, a, amp, ph, rpm,
                                            monitor.alarm.level))
            out.overall.append(overall)
            if good and rpm > 0:
                picked.append((frame, rpm, good))
        if picked and self._modes is not None:  # set with the prediction
            self._peaks(picked, band, self._modes, out)

    def _peaks(self, picked: list[tuple[SpectrumFrame, float, list[int]]],
               band: tuple[float, float], modes: ModeTable, out: ComparatorOutput) -> None:
        """
        Pick the peaks of segments [(frame, rpm > 0, good channel indices)]; update the drift.

        The spectrum searched is the mean over the good channels of each
        channel's PSD over its median (a flat noise floor, whatever the
        sensor's gain).
        """
        cfg = self.config
        n_channels = len(self.channels)
        # Scratch rows (segment-major, then channel) for the in-place median; DC left out.
        norms = _row_median(np.concatenate([frame.psd.T[:, 1:] for frame, _, _ in picked]))
        freqs_hz = picked[0][0].freqs_hz
        spectra = np.empty((len(picked), freqs_hz.size))
        for k, (frame, _, good) in enumerate(picked):
            norm = norms[k * n_channels:(k + 1) * n_channels]
            psd = frame.psd.T  # (n_channels, n_freq), contiguous
            if len(good) < n_channels:
                psd, norm = psd[good], norm[good]
            np.matmul(1.0 / np.where(norm > 0, norm, 1.0), psd, out=spectra[k])
            spectra[k] /= len(good)
        found = pick_peaks_each(freqs_hz, spectra, cfg.peak_count, cfg.peak_prominence_db, band)
        for (frame, rpm, _), (peaks, _) in zip(picked, found):
            out.peaks.append(PeakFrame(frame.stamp_ns, rpm, peaks))
            self.drift.update(frame.stamp_ns, peaks, modes.at(rpm),
                              self._orders() * rpm / 60.0, band)

    # -- outputs ----------------------------------------------------------
    def _sources(self, critical: AlarmLevel,
                 health: list[tuple[str, AlarmLevel]]) -> list[tuple[str, int]]:
        """
        Return [(source, level)] of every alarm source in statuses() order, no formatting.

        ``critical`` the critical-speed level, ``health`` the sensor-health
        (source, level) pairs, as :meth:`_finish` read them.
        """
        pairs: list[tuple[str, int]] = [(self.critical.SOURCE, critical)]
        pairs += [(source, alarm.level) for source, alarm in self._level_alarms]
        pairs.append((self.drift.SOURCE, self.drift.level))
        pairs += health
        return pairs

    def _status(self, source: str) -> AlarmStatus:
        """Return the AlarmStatus of one source (without the first-out mark)."""
        if source == self.critical.SOURCE:
            return self.critical.status()
        if source == self.drift.SOURCE:
            return self.drift.status()
        kind, name = source.split('/', 1)
        if kind == 'vibration_level':
            return self.levels[name].status()
        return self.health.speed_status() if name == 'speed' else \
            self.health.channel_status(name)

    def statuses(self) -> list[AlarmStatus]:
        """Return every AlarmStatus: critical speed, levels per sensor, drift, sensor health."""
        statuses = [self.critical.status()]
        statuses += [self.levels[name].status() for name in self.channels if name in self.levels]
        statuses.append(self.drift.status())
        statuses += self.health.statuses(self.channels)
        self.first_out.update(statuses)
        return self.first_out.mark(statuses)

    def _finish(self, out: ComparatorOutput, stamp_ns: Optional[int] = None, *,
                speed_only: bool = False) -> ComparatorOutput:
        """
        Add level-change events since the last call and log every event.

        Only the levels are compared on every call; a status (with its
        operator text) is formatted only for a source whose level changed.
        ``speed_only`` after a speed sample or a clock tick: the vibration
        levels and the drift change only in on_vibration and on_prediction,
        whose outputs compare every source, so every source is compared only
        when the critical-speed level or the sensor-health levels (the kept
        list, the same object while no level can have changed) are new.
        """
        critical, health = self.critical.level, self.health.levels(self.channels)
        pairs = None if speed_only and critical == self._last_critical and \
            health is self._last_health else self._sources(critical, health)
        self._last_critical, self._last_health = critical, health
        if pairs is not None and pairs != self._last_pairs:
            self._last_pairs = pairs
            self.first_out.update_levels(pairs)
            if stamp_ns is None:
                stamp_ns = self.health.now_ns or 0
            for source, level in pairs:
                if self._last_levels.get(source, None) != level:
                    if source in self._last_levels or level != STALE:
                        message = self._status(source).message
                        out.events.append(AlarmEvent(stamp_ns, source, level, 'level',
                                                     f'{LEVEL_NAMES[level]}: {message}'))
                    self._last_levels[source] = level
        if out.events:
            out.events.sort(key=lambda e: e.stamp_ns)
            self.log.extend(out.events)
        out.channels = self.channels
        return out

    def level_key(self) -> tuple[tuple[str, int], ...]:
        """Return (source, level) pairs; publish the alarms when this changes."""
        return tuple(sorted(self._last_levels.items()))
