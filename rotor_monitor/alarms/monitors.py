"""
Operator alarm logic (pure Python, no ROS): API 670-style alert/danger states.

Every monitor takes message time stamps (integer ns), never the wall clock,
so replaying a bag reproduces the live alarm history exactly. Levels are
rotor_monitor.records OK / WARN / ERROR / STALE (alert = WARN, danger =
ERROR).

* :class:`AlertDangerAlarm` - two setpoints, hysteresis, on/off delays.
* :class:`CriticalSpeedMonitor` - running speed against each predicted
  critical speed and its API 684 required separation margin (a percentage
  of the running speed, :func:`separation_pct`): WARN inside the margin;
  ERROR when the machine dwells there: more than ``dwell_time_s`` inside
  while quasi-steady (speed rate below ``steady_rate_rpm_s``, robust
  estimate over 1 s, :class:`SpeedRate`), or inside longer than
  ``max_inside_time_s`` at any rate. A pass (entry on one side, exit on the
  other) is reported as an event, a sweep through a wide margin is no trip.
* :class:`VibrationLevelMonitor` - RMS velocity per sensor against ISO
  20816-3 zone boundaries (default group 2, flexible support: zone B/C
  4.5 mm/s alert, C/D 7.1 mm/s danger), setpoints multiplied while the
  speed is inside a critical-speed margin.
* :class:`ModelDriftMonitor` - measured resonance peaks against the
  predicted natural frequencies at the running speed.
* :class:`SensorHealthMonitor` - stale data, NaN/inf, clipped, flat-lined
  blocks, sample gaps and time going backwards; counted, never raised.
* :class:`FirstOut` - which source alarmed first since all were OK.
"""
import bisect
from collections import deque
from dataclasses import dataclass
import math
import statistics

import numpy as np
from rotor_model.errors import ConfigError
from rotor_model.pairing import pair, separation_tolerance_pct
from rotor_monitor.records import AlarmEvent, AlarmStatus, ERROR, LEVEL_NAMES, OK, STALE, WARN

NS = 1_000_000_000
ISO_20816_ZONES_MM_S = (2.3, 4.5, 7.1)


def _fmt(value, digits=1):
    """Return a number for an operator screen (fixed decimals, 'nan' kept)."""
    return f'{value:.{digits}f}'


@dataclass(frozen=True)
class SetpointConfig:
    """
    Alert/danger setpoints in the units of the watched value.

    ``hysteresis`` fraction of a setpoint the value must fall below it to
    clear; ``on_delay_s`` time the value must stay above a setpoint before it
    alarms; ``off_delay_s`` time below (minus hysteresis) before it clears.
    """

    alert: float
    danger: float
    hysteresis: float = 0.05
    on_delay_s: float = 1.0
    off_delay_s: float = 2.0

    def __post_init__(self):
        """Reject inconsistent setpoints, naming the field."""
        if not self.alert <= self.danger:
            raise ConfigError(f'alert={self.alert} must be <= danger={self.danger}')
        if not 0.0 <= self.hysteresis < 1.0:
            raise ConfigError(f'hysteresis={self.hysteresis}, must be in [0, 1)')
        if self.on_delay_s < 0 or self.off_delay_s < 0:
            raise ConfigError(f'on_delay_s={self.on_delay_s}, off_delay_s={self.off_delay_s} '
                              'must be >= 0 s')


class _Threshold:
    """One latched setpoint with on/off delays (time in ns)."""

    def __init__(self):
        self.active = False
        self.since_ns = None

    def update(self, above, below, stamp_ns, on_ns, off_ns):
        """Advance with ``above`` (>= setpoint) / ``below`` (< setpoint - hysteresis)."""
        moving = below if self.active else above
        if not moving:
            self.since_ns = None
            return
        if self.since_ns is None:
            self.since_ns = stamp_ns
        if stamp_ns - self.since_ns >= (off_ns if self.active else on_ns):
            self.active = not self.active
            self.since_ns = None


class AlertDangerAlarm:
    """
    API 670-style two-level alarm on one scalar.

    Alert and danger are separate latched thresholds, each with its own on
    and off delay timer, so a value that jumps straight to danger raises
    both after ``on_delay_s``. NaN values leave the state unchanged.
    """

    def __init__(self, config):
        """Start OK with the given SetpointConfig."""
        self.config = config
        self._alert = _Threshold()
        self._danger = _Threshold()
        self._delays_ns = (int(config.on_delay_s * NS), int(config.off_delay_s * NS))

    @property
    def level(self):
        """OK, WARN (alert) or ERROR (danger)."""
        return ERROR if self._danger.active else WARN if self._alert.active else OK

    def update(self, value, stamp_ns, multiplier=1.0):
        """Feed ``value`` at ``stamp_ns`` with setpoints scaled by ``multiplier``; return level."""
        if not math.isfinite(value):
            return self.level
        c = self.config
        on_ns, off_ns = self._delays_ns
        for threshold, setpoint in ((self._alert, c.alert), (self._danger, c.danger)):
            setpoint *= multiplier
            threshold.update(value >= setpoint, value < setpoint * (1.0 - c.hysteresis),
                             stamp_ns, on_ns, off_ns)
        return self.level


def separation_pct(rpm, critical_rpm):
    """
    Return the separation (%) of a critical speed from the running speed, API 684 style.

    (N - N_c) / N * 100: the margin is a percentage of the running speed N,
    as API 684 states it for the operating range, so N is inside a margin m
    when N_c / (1 + m) <= N <= N_c / (1 - m). Positive above the critical;
    -inf when the shaft is not turning forward.
    """
    return (rpm - critical_rpm) / rpm * 100.0 if rpm > 0 else -math.inf


@dataclass(frozen=True)
class CriticalSpeedConfig:
    """
    Critical-speed proximity settings.

    ``dwell_time_s`` quasi-steady time accumulated inside a margin before
    ERROR; ``steady_rate_rpm_s`` below this speed rate (rpm/s, see
    :class:`SpeedRate`) the machine counts as quasi-steady, faster it is
    sweeping through (a run-up or coast-down pass, WARN only);
    ``max_inside_time_s`` time inside a margin before ERROR whatever the
    rate; ``hysteresis_pct`` (percent, like the margin, see
    :func:`separation_pct`) the speed must leave the margin by to exit;
    ``off_delay_s`` time outside before the WARN clears;
    ``default_margin_pct`` used when a prediction carries no API 684 margin;
    ``max_acceleration_rpm_s`` faster speed changes are implausible
    (counted, ignored); ``stale_timeout_s`` no speed for longer -> STALE.
    """

    dwell_time_s: float = 10.0
    hysteresis_pct: float = 1.0
    off_delay_s: float = 0.5
    default_margin_pct: float = 15.0
    max_acceleration_rpm_s: float = 10000.0
    stale_timeout_s: float = 1.0
    steady_rate_rpm_s: float = 20.0
    max_inside_time_s: float = 60.0

    def __post_init__(self):
        """Reject settings the dwell logic cannot use, naming the field."""
        if not self.steady_rate_rpm_s >= 0.0:
            raise ConfigError(f'steady_rate_rpm_s={self.steady_rate_rpm_s}, must be >= 0 rpm/s')
        if not self.max_inside_time_s > 0.0:
            raise ConfigError(f'max_inside_time_s={self.max_inside_time_s}, must be > 0 s')
        if not self.dwell_time_s >= 0.0:
            raise ConfigError(f'dwell_time_s={self.dwell_time_s}, must be >= 0 s')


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

    def __init__(self, window_s=1.0, update_s=0.1, capacity=4096):
        """Keep the samples of the last ``window_s`` (at most ``capacity``)."""
        self.window_ns = int(window_s * NS)
        self.update_ns = int(update_s * NS)
        self._t = np.zeros(capacity, np.int64)
        self._rpm = np.zeros(capacity)
        self._size = 0
        self._rate = math.nan
        self._estimated_ns = None

    def reset(self):
        """Forget every sample (after stale speed)."""
        self._size = 0
        self._rate = math.nan
        self._estimated_ns = None

    def append(self, stamp_ns, rpm):
        """Add one speed sample (stamps increasing); re-estimate the rate when due."""
        if self._size == self._t.size:
            keep = min(self._size // 2, self._size - int(np.searchsorted(
                self._t[:self._size], stamp_ns - self.window_ns)))
            self._t[:keep] = self._t[self._size - keep:self._size]
            self._rpm[:keep] = self._rpm[self._size - keep:self._size]
            self._size = keep
        self._t[self._size] = stamp_ns
        self._rpm[self._size] = rpm
        self._size += 1
        if self._estimated_ns is not None and stamp_ns - self._estimated_ns < self.update_ns:
            return
        first = int(np.searchsorted(self._t[:self._size], stamp_ns - self.window_ns))
        # A speed slower than one sample per window: the last two samples.
        first = max(min(first, self._size - 2), 0)
        t, rpm = self._t[first:self._size], self._rpm[first:self._size]
        half = t.size // 2
        if half:
            slopes = (rpm[half:] - rpm[:t.size - half]) / (t[half:] - t[:t.size - half])
            # np.sort beats np.median's overhead on these ~50 values.
            slopes.sort()
            mid = slopes.size // 2
            median = slopes[mid] if slopes.size % 2 else 0.5 * (slopes[mid - 1] + slopes[mid])
            self._rate = float(median) * NS
            self._estimated_ns = stamp_ns

    @property
    def rpm_s(self):
        """Speed rate (rpm/s) estimated at the latest due sample; NaN before two samples."""
        return self._rate


class _CriticalBand:
    """State of one critical speed: inside its margin since when, entered from which side."""

    def __init__(self, critical, margin_pct):
        self.critical = critical
        self.margin_pct = margin_pct
        self.entry_ns = None
        self.entry_side = 0
        self.entry_rpm = math.nan
        self.outside_since_ns = None
        self.steady_ns = 0
        self.tripped = False

    def clear(self):
        """Forget the stay inside the margin."""
        self.entry_ns, self.tripped, self.outside_since_ns, self.steady_ns = None, False, None, 0

    def label(self):
        """Return the operator name of this critical speed."""
        c = self.critical
        return (f'{c.rpm:.0f} rpm (mode {c.mode_index} {c.family} {c.whirl}, '
                f'order {c.order:g}, {c.frequency_hz:.1f} Hz)')


class CriticalSpeedMonitor:
    """
    Running speed of the reference shaft against the predicted critical speeds.

    Feed :meth:`update` with (stamp_ns, rpm); it returns the AlarmEvent list
    of that step. :meth:`status` gives the 'critical_speed' AlarmStatus.
    Inside a margin the level is WARN; it becomes ERROR (a dwell) when the
    quasi-steady time inside (speed rate below ``steady_rate_rpm_s``)
    exceeds ``dwell_time_s``, or the whole time inside exceeds
    ``max_inside_time_s``. Only the bands near the speed are stepped (the
    others cannot change state), so many critical speeds cost little.
    """

    SOURCE = 'critical_speed'

    def __init__(self, config=CriticalSpeedConfig()):
        """Start with no critical speeds and no speed (STALE)."""
        self.config = config
        self._bands = []
        self._inside = set()
        self._tripped = set()
        self._order = []
        self._sorted_rpm = []
        self._reach = 0.0
        self._last_ns = None
        self._last_rpm = math.nan
        self._stale = True
        self.rate = SpeedRate()
        self._dwell_ns = config.dwell_time_s * NS
        self._max_inside_ns = config.max_inside_time_s * NS
        self.implausible = 0
        self.last_event = ''

    def set_critical_speeds(self, critical_speeds):
        """Replace the watched critical speeds (list of rotor_model.results.CriticalSpeed)."""
        default = self.config.default_margin_pct
        self._bands = [_CriticalBand(c, c.required_margin_pct if c.required_margin_pct > 0
                                     else default) for c in critical_speeds]
        self._inside = set()
        self._tripped = set()
        self._order = sorted(range(len(self._bands)), key=lambda i: self._bands[i].critical.rpm)
        self._sorted_rpm = [self._bands[i].critical.rpm for i in self._order]
        # A band can only be entered within this fraction of the speed (largest margin).
        self._reach = max((b.margin_pct for b in self._bands), default=0.0) / 100.0 + 1e-9

    @property
    def passing(self):
        """Return True while the speed is inside any critical-speed margin."""
        return bool(self._inside)

    @property
    def level(self):
        """STALE without recent speed, else ERROR after a dwell, WARN inside a margin, OK."""
        if self._stale:
            return STALE
        if self._tripped:
            return ERROR
        return WARN if self._inside else OK

    def update(self, stamp_ns, rpm):
        """Advance with one plausible speed; return the AlarmEvent list of this step."""
        events = []
        if self._last_ns is not None and stamp_ns <= self._last_ns:
            return events
        if self._last_ns is not None and not self._stale:
            rate = abs(rpm - self._last_rpm) / ((stamp_ns - self._last_ns) / NS)
            if rate > self.config.max_acceleration_rpm_s:
                self.implausible += 1
                return events
        was_stale, before = self._stale, self.level
        self._stale = False
        if was_stale:
            self.rate.reset()
        self.rate.append(stamp_ns, rpm)
        cfg = self.config
        # One rate for every band of this step; NaN (no rate yet) counts as steady: the safe side.
        steady = not abs(self.rate.rpm_s) >= cfg.steady_rate_rpm_s
        last_rpm = self._last_rpm
        for i in self._candidates(rpm, was_stale):
            band = self._bands[i]
            critical = band.critical.rpm
            offset_pct = separation_pct(rpm, critical)
            if band.entry_ns is None:
                # Outside its margin and not passed since the last sample: nothing changes
                # (the common case, so it is not stepped).
                if abs(offset_pct) > band.margin_pct and not (
                        not was_stale and (last_rpm - critical) * (rpm - critical) < 0):
                    continue
                events.extend(self._outside(i, stamp_ns, rpm, offset_pct, was_stale))
            elif abs(offset_pct) <= band.margin_pct + cfg.hysteresis_pct:
                band.outside_since_ns = None
                if steady:
                    band.steady_ns += stamp_ns - self._last_ns
                if not band.tripped and (band.steady_ns >= self._dwell_ns or
                                         stamp_ns - band.entry_ns >= self._max_inside_ns):
                    events.append(self._trip(i, stamp_ns))
            else:
                events.extend(self._leaving(i, stamp_ns, rpm, offset_pct))
        self._last_ns, self._last_rpm = stamp_ns, rpm
        if self.level != before:
            events.append(self._level_event(stamp_ns))
        return events

    def _candidates(self, rpm, was_stale):
        """
        Return the indices (original order) of the bands this speed can change.

        Bands inside their margin, bands whose critical speed lies within the
        largest margin of ``rpm``, and bands passed since the last sample;
        every other band is outside with no crossing and keeps its state.
        """
        low, high = sorted((rpm * (1.0 - self._reach), rpm * (1.0 + self._reach)))
        if not was_stale and math.isfinite(self._last_rpm):
            low, high = min(low, self._last_rpm), max(high, self._last_rpm)
        near = self._order[bisect.bisect_left(self._sorted_rpm, low):
                           bisect.bisect_right(self._sorted_rpm, high)]
        if not self._inside:
            return sorted(near)
        return sorted(self._inside.union(near))

    def _outside(self, index, stamp_ns, rpm, offset_pct, was_stale):
        """Step band ``index`` while outside its margin: a pass between samples or an entry."""
        band = self._bands[index]
        c = band.critical
        side = 1 if offset_pct > 0 else -1
        if abs(offset_pct) > band.margin_pct:
            # Both samples outside the margin but on either side: passed between them.
            kind = 'run-up' if side > 0 else 'coast-down'
            return [self._event(stamp_ns, WARN, 'critical_pass',
                                f'{kind} through critical speed {band.label()} between '
                                'two speed samples')]
        band.entry_ns, band.entry_rpm, band.steady_ns = stamp_ns, rpm, 0
        # After a stale gap the side it came from is unknown.
        last_side = 1 if self._last_rpm > c.rpm else -1
        band.entry_side = 0 if was_stale or math.isnan(self._last_rpm) else last_side
        band.outside_since_ns = None
        self._inside.add(index)
        return []

    def _trip(self, index, stamp_ns):
        """Return the dwell event of band ``index`` (quasi-steady or whole time inside)."""
        band, cfg = self._bands[index], self.config
        band.tripped = True
        self._tripped.add(index)
        if band.steady_ns >= self._dwell_ns:
            return self._event(stamp_ns, ERROR, 'critical_dwell',
                               f'dwelling {band.steady_ns / NS:.1f} s quasi-steady '
                               f'(|dN/dt| < {cfg.steady_rate_rpm_s:g} rpm/s) within '
                               f'{band.margin_pct:.1f} % of critical speed {band.label()}')
        return self._event(stamp_ns, ERROR, 'critical_dwell',
                           f'inside {band.margin_pct:.1f} % of critical speed '
                           f'{band.label()} for {(stamp_ns - band.entry_ns) / NS:.1f} s '
                           f'(max_inside_time_s {cfg.max_inside_time_s:g} s)')

    def _leaving(self, index, stamp_ns, rpm, offset_pct):
        """Step band ``index`` beyond margin + hysteresis: exit after ``off_delay_s``."""
        band, cfg = self._bands[index], self.config
        side = 1 if offset_pct > 0 else -1
        if band.outside_since_ns is None:
            band.outside_since_ns = stamp_ns
        if stamp_ns - band.outside_since_ns < cfg.off_delay_s * NS:
            return []
        duration_s = (stamp_ns - band.entry_ns) / NS
        if band.entry_side and side != band.entry_side:
            kind = 'run-up' if side > 0 else 'coast-down'
            rate = abs(rpm - band.entry_rpm) / max(duration_s, 1e-9)
            text = (f'{kind} through critical speed {band.label()} in {duration_s:.1f} s '
                    f'({rate:.0f} rpm/s)')
            event = self._event(stamp_ns, WARN if not band.tripped else ERROR, 'critical_pass',
                                text)
        else:
            event = self._event(stamp_ns, WARN, 'critical_approach',
                                f'left the margin of critical speed {band.label()} after '
                                f'{duration_s:.1f} s without passing it')
        band.clear()
        self._inside.discard(index)
        self._tripped.discard(index)
        return [event]

    def _event(self, stamp_ns, level, kind, message):
        """Return an AlarmEvent of this source and remember it for the status."""
        self.last_event = message
        return AlarmEvent(stamp_ns, self.SOURCE, level, kind, message)

    def _level_event(self, stamp_ns):
        """Return the level-change event after a step."""
        return AlarmEvent(stamp_ns, self.SOURCE, self.level, 'level',
                          f'critical_speed {LEVEL_NAMES[self.level]}: {self.status().message}')

    def tick(self, now_ns):
        """Turn STALE when no speed came for ``stale_timeout_s``; return events."""
        if self._stale or self._last_ns is None:
            self._stale = True
            return []
        if now_ns - self._last_ns <= self.config.stale_timeout_s * NS:
            return []
        self._stale = True
        for band in self._bands:
            band.clear()
        self._inside, self._tripped = set(), set()
        self.rate.reset()
        return [AlarmEvent(now_ns, self.SOURCE, STALE, 'level',
                           f'no speed for {(now_ns - self._last_ns) / NS:.1f} s')]

    def status(self):
        """Return the 'critical_speed' AlarmStatus (worst band named in the message)."""
        rpm = self._last_rpm
        values = {'speed_rpm': _fmt(rpm), 'speed_hz': _fmt(rpm / 60.0, 2),
                  'speed_rate_rpm_s': _fmt(self.rate.rpm_s),
                  'implausible_speed_samples': str(self.implausible),
                  'last_event': self.last_event}
        nearest = min(self._bands, key=lambda b: abs(rpm - b.critical.rpm), default=None)
        if nearest is not None and math.isfinite(rpm):
            c = nearest.critical
            values.update({
                'nearest_critical_rpm': _fmt(c.rpm), 'nearest_mode': str(c.mode_index),
                'separation_pct': _fmt(separation_pct(rpm, c.rpm)),
                'required_margin_pct': _fmt(nearest.margin_pct)})
        level = self.level
        inside = [self._bands[i] for i in sorted(self._inside)]
        if level == STALE:
            message = 'no speed data'
        elif inside:
            worst = max(inside, key=lambda b: (b.tripped, -abs(rpm - b.critical.rpm)))
            inside_s = (self._last_ns - worst.entry_ns) / NS
            what = 'dwelling' if worst.tripped else 'inside'
            message = (f'{what} {worst.margin_pct:.1f} % margin of critical speed '
                       f'{worst.label()} for {inside_s:.1f} s '
                       f'({worst.steady_ns / NS:.1f} s quasi-steady)')
        else:
            message = 'clear of all critical speeds'
        return AlarmStatus(self.SOURCE, level, message, values)


class VibrationLevelMonitor:
    """
    RMS velocity of one sensor against alert/danger setpoints (mm/s).

    The default setpoints are the ISO 20816-3 group 2 flexible-support
    zone boundaries B/C and C/D; ``passing_multiplier`` scales them while the
    speed is inside a critical-speed margin (an expected transient).
    """

    def __init__(self, sensor, config=SetpointConfig(ISO_20816_ZONES_MM_S[1],
                                                     ISO_20816_ZONES_MM_S[2]),
                 passing_multiplier=2.0):
        """Watch ``sensor`` with a SetpointConfig in mm/s RMS."""
        self.sensor = sensor
        self.source = f'vibration_level/{sensor}'
        self.alarm = AlertDangerAlarm(config)
        self.passing_multiplier = float(passing_multiplier)
        self.velocity_rms_mm_s = math.nan
        self.multiplier = 1.0

    def update(self, velocity_rms_mm_s, stamp_ns, passing):
        """Feed one overall level; return the level-change events."""
        before = self.alarm.level
        self.multiplier = self.passing_multiplier if passing else 1.0
        self.velocity_rms_mm_s = velocity_rms_mm_s
        level = self.alarm.update(velocity_rms_mm_s, stamp_ns, self.multiplier)
        if level == before:
            return []
        return [AlarmEvent(stamp_ns, self.source, level, 'level',
                           f'{self.sensor}: {LEVEL_NAMES[level]} '
                           f'at {velocity_rms_mm_s:.2f} mm/s RMS')]

    def status(self):
        """Return the 'vibration_level/<sensor>' AlarmStatus with the ISO 20816 zone."""
        v = self.velocity_rms_mm_s
        zone = 'ABCD'[int(np.searchsorted(ISO_20816_ZONES_MM_S, v, side='right'))] \
            if math.isfinite(v) else '-'
        c = self.alarm.config
        level = self.alarm.level
        message = (f'{v:.2f} mm/s RMS, zone {zone}' if math.isfinite(v) else 'no level yet')
        if self.multiplier != 1.0:
            message += f' (setpoints x{self.multiplier:g} while passing a critical speed)'
        return AlarmStatus(self.source, level, message, {
            'velocity_rms_mm_s': _fmt(v, 3), 'zone': zone,
            'alert_mm_s': _fmt(c.alert * self.multiplier, 2),
            'danger_mm_s': _fmt(c.danger * self.multiplier, 2)})


@dataclass(frozen=True)
class ModelDriftConfig:
    """
    Model drift settings.

    Measured peaks pair with the predicted natural frequencies through the
    shared :func:`rotor_model.pairing.pair`: one peak per mode and one mode
    per peak, modes inside the spectrum's band only, within the mode's own
    tolerance (half its separation from the neighbouring modes, at most
    ``search_pct``, :func:`rotor_model.pairing.separation_tolerance_pct`).
    A paired peak further than ``tolerance_pct`` for ``on_delay_s`` raises
    WARN; a mode without a peak is not judged. Peaks within
    ``order_exclusion_pct`` of an order line are forced response, not
    resonance, and are ignored. The measured frequency is the median of the
    last ``averages`` matched peaks (a resonance peak in a running spectrum
    jitters by about a bin).
    """

    tolerance_pct: float = 5.0
    averages: int = 8
    search_pct: float = 25.0
    order_exclusion_pct: float = 2.0
    on_delay_s: float = 10.0
    off_delay_s: float = 5.0


class ModelDriftMonitor:
    """Measured resonance peaks against the predicted natural frequencies at the running speed."""

    SOURCE = 'model_drift'

    def __init__(self, config=ModelDriftConfig()):
        """Start with no modes."""
        self.config = config
        self._setpoints = SetpointConfig(config.tolerance_pct, math.inf, 0.2, config.on_delay_s,
                                         config.off_delay_s)
        self._alarms = {}
        self._last = {}
        self._history = {}
        # The mode alarms change only in update(): their worst level is kept, not re-scanned.
        self._level = OK

    def update(self, stamp_ns: int, peaks_hz, modes, order_hz,
               band_hz: tuple | None = None) -> list:
        """
        Compare one spectrum's peaks with the modes; return level-change events.

        ``peaks_hz`` (k,) measured peak frequencies; ``modes`` a ModesAtSpeed;
        ``order_hz`` (n_orders,) order-line frequencies at the running speed;
        ``band_hz`` (low, high) band the peaks were searched in (modes
        outside it cannot be seen and are not paired). Peaks and modes pair
        one-to-one (see :class:`ModelDriftConfig`).
        """
        cfg = self.config
        peaks = np.asarray(peaks_hz, dtype=np.float64)
        if peaks.size and np.size(order_hz):
            near = np.abs(peaks[:, None] / np.asarray(order_hz)[None, :] - 1.0)
            peaks = peaks[~np.any(near * 100.0 <= cfg.order_exclusion_pct, axis=1)]
        events = []
        f_pred = np.asarray(modes.frequency_hz, dtype=np.float64)
        if not peaks.size or not f_pred.size:
            return events
        peaks = peaks[peaks > 0]
        valid = np.flatnonzero(f_pred > 0)
        pairing = pair(peaks, f_pred[valid],
                       separation_tolerance_pct(f_pred[valid], cfg.search_pct),
                       band_hz=band_hz)
        for found in pairing.pairs:
            m = int(valid[found.predicted])
            index = int(modes.mode_index[m])
            alarm = self._alarms.get(index)
            if alarm is None:
                alarm = self._alarms[index] = AlertDangerAlarm(self._setpoints)
            history = self._history.get(index)
            if history is None:
                history = self._history[index] = deque(maxlen=cfg.averages)
            history.append(float(peaks[found.measured]))
            f_meas = float(statistics.median(history))  # np.median costs 20x on 8 values
            predicted = float(f_pred[m])
            error = (f_meas / predicted - 1.0) * 100.0
            before = alarm.level
            alarm.update(abs(error), stamp_ns)
            self._last[index] = (f'{modes.family[m]} {modes.whirl[m]}', predicted, f_meas, error)
            if alarm.level != before:
                events.append(AlarmEvent(stamp_ns, self.SOURCE, alarm.level, 'level',
                                         self._describe(index)))
        self._level = WARN if any(a.level > OK for a in self._alarms.values()) else OK
        return events

    def _describe(self, index):
        """Return 'mode i (family whirl) predicted .. Hz, measured .. Hz (error %)'."""
        name, f_pred, f_meas, err = self._last[index]
        return (f'mode {index} ({name}) predicted {f_pred:.1f} Hz, measured {f_meas:.1f} Hz '
                f'({err:+.1f} %)')

    @property
    def level(self):
        """WARN while any mode has drifted, else OK."""
        return self._level

    def status(self):
        """Return the 'model_drift' AlarmStatus naming every drifted mode and its error."""
        drifted = [i for i, a in self._alarms.items() if a.level > OK]
        values = {}
        for index, (_, f_pred, f_meas, err) in sorted(self._last.items()):
            values[f'mode_{index}_predicted_hz'] = _fmt(f_pred, 2)
            values[f'mode_{index}_measured_hz'] = _fmt(f_meas, 2)
            values[f'mode_{index}_error_pct'] = _fmt(err, 1)
        if drifted:
            message = '; '.join(self._describe(i) for i in sorted(drifted))
        else:
            message = f'{len(self._last)} modes matched within {self.config.tolerance_pct:g} %'
        return AlarmStatus(self.SOURCE, WARN if drifted else OK, message, values)


@dataclass(frozen=True)
class SensorHealthConfig:
    """
    Sensor health settings.

    ``stale_timeout_s`` no data for longer -> STALE; ``full_scale_m_s2``
    input range (a block with more than ``clip_fraction`` of its samples at
    >= 99 % of it is clipped); ``flat_ptp_m_s2`` a block whose peak-to-peak is
    at most this is flat-lined; ``gap_samples`` a stamp later than expected
    by more than this many sample periods is a gap; ``hold_s`` how long a
    bad block keeps the WARN.
    """

    stale_timeout_s: float = 1.0
    full_scale_m_s2: float = 490.3
    clip_fraction: float = 0.001
    flat_ptp_m_s2: float = 1e-4
    gap_samples: float = 1.5
    hold_s: float = 2.0


@dataclass
class BlockCheck:
    """
    Verdict on one vibration block.

    ``drop`` do not use it (time backwards / overlap); ``restart`` the
    stream is discontinuous before it (gap, rate or channel change);
    ``bad`` (n_channels,) bool, channels with NaN/inf, clipping or a flat
    line; ``samples`` float64 copy with non-finite values set to 0.
    """

    drop: bool
    restart: bool
    bad: np.ndarray
    samples: np.ndarray


_COUNTERS = ('blocks', 'nonfinite_blocks', 'clipped_blocks', 'flat_blocks')


class SensorHealthMonitor:
    """Counts and reports bad data per vibration channel and for the speed; never raises."""

    def __init__(self, config=SensorHealthConfig()):
        """Start with nothing seen (every source STALE)."""
        self.config = config
        self.stream = {'gaps': 0, 'time_backwards': 0, 'restarts': 0, 'malformed': 0}
        self.speed = {'samples': 0, 'nonfinite': 0, 'time_backwards': 0, 'implausible': 0}
        self._channels = {}
        self._last_block = None
        self._speed_ns = None
        self._speed_problem_ns = None
        self._now_ns = None
        self._sources = {}
        # Integer ns (the stamps are ns since 1970, beyond float precision): t - last > floor(T)
        # is t - last > T for integer times.
        self._stale_ns = math.floor(config.stale_timeout_s * NS)
        self._hold_ns = math.floor(config.hold_s * NS)
        self._levels_cache = None

    def check_block(self, block):
        """Return the BlockCheck of a VibrationBlock and count its problems."""
        cfg = self.config
        fs, n = block.sample_rate_hz, block.samples.shape[0]
        self._now_ns = block.stamp_ns if self._now_ns is None else max(self._now_ns,
                                                                       block.stamp_ns)
        restart = False
        last = self._last_block
        if last is not None:
            expected = last[0] + int(round(last[1] * 1e9 / last[2]))
            tolerance = cfg.gap_samples * 1e9 / fs
            if (block.channels, fs) != (last[3], last[2]):
                self.stream['restarts'] += 1
                restart = True
            elif block.stamp_ns < expected - tolerance:
                self.stream['time_backwards'] += 1
                return BlockCheck(True, False, np.zeros(len(block.channels), bool), None)
            elif block.stamp_ns > expected + tolerance:
                self.stream['gaps'] += 1
                restart = True
        self._last_block = (block.stamp_ns, n, fs, block.channels)
        self._levels_cache = None
        # Channel-major copy: a reduction along axis 0 of (n, n_channels) is strided and
        # costs ten times one along contiguous rows.
        rows = np.ascontiguousarray(np.asarray(block.samples, dtype=np.float64).T)
        finite = np.isfinite(rows)
        nonfinite = ~finite.all(axis=1)
        if nonfinite.any():
            rows = np.where(finite, rows, 0.0)
        at_full_scale = np.count_nonzero(np.abs(rows) >= 0.99 * cfg.full_scale_m_s2, axis=1)
        clipped = at_full_scale / max(n, 1) > cfg.clip_fraction
        flat = np.ptp(rows, axis=1) <= cfg.flat_ptp_m_s2 if n else np.ones_like(clipped)
        for i, name in enumerate(block.channels):
            ch = self._channels.setdefault(name, dict.fromkeys(_COUNTERS, 0) | {
                'last_ns': None, 'problem_ns': None, 'problem': ''})
            ch['blocks'] += 1
            ch['last_ns'] = block.stamp_ns
            problems = [label for flag, label, key in (
                (nonfinite[i], 'NaN/inf samples', 'nonfinite_blocks'),
                (clipped[i], 'clipped', 'clipped_blocks'),
                (flat[i] and not nonfinite[i], 'flat-lined', 'flat_blocks')) if flag]
            for flag, key in ((nonfinite[i], 'nonfinite_blocks'), (clipped[i], 'clipped_blocks'),
                              (flat[i] and not nonfinite[i], 'flat_blocks')):
                ch[key] += int(bool(flag))
            if problems:
                ch['problem_ns'], ch['problem'] = block.stamp_ns, ', '.join(problems)
        return BlockCheck(False, restart, nonfinite | clipped | flat, rows.T)

    def check_speed(self, sample, index):
        """Return True when shaft ``index`` of a SpeedSample is usable; count problems."""
        self.speed['samples'] += 1
        if self._speed_ns is None or self._now_ns - self._speed_ns > self._stale_ns:
            self._levels_cache = None  # the speed comes back from STALE
        self._now_ns = sample.stamp_ns if self._now_ns is None else max(self._now_ns,
                                                                        sample.stamp_ns)
        value = float(sample.velocity_rad_s[index])
        if not math.isfinite(value):
            self.speed['nonfinite'] += 1
            self._speed_problem_ns = sample.stamp_ns
            self._levels_cache = None
            return False
        if self._speed_ns is not None and sample.stamp_ns <= self._speed_ns:
            self.speed['time_backwards'] += 1
            self._speed_problem_ns = sample.stamp_ns
            self._levels_cache = None
            return False
        self._speed_ns = sample.stamp_ns
        return True

    def speed_problem(self, stamp_ns, counter):
        """Count a speed sample rejected elsewhere (e.g. 'implausible') and raise the WARN."""
        self.speed[counter] += 1
        self._speed_problem_ns = stamp_ns
        self._levels_cache = None

    @property
    def now_ns(self):
        """Latest time seen (ns): data stamps or the clock given to :meth:`tick`."""
        return self._now_ns

    def tick(self, now_ns):
        """Advance the clock used for staleness (ns of the node clock)."""
        self._now_ns = now_ns if self._now_ns is None else max(self._now_ns, now_ns)

    def _level(self, last_ns, problem_ns):
        """Return STALE / WARN / OK from the last data time and the last problem time."""
        if last_ns is None or self._now_ns - last_ns > self._stale_ns:
            return STALE
        if problem_ns is not None and self._now_ns - problem_ns <= self._hold_ns:
            return WARN
        return OK

    def _until(self, last_ns, problem_ns):
        """Return the latest clock (ns) at which :meth:`_level` surely keeps its value."""
        if last_ns is None or self._now_ns - last_ns > self._stale_ns:
            return math.inf  # STALE until new data, which drops the cache
        until = last_ns + self._stale_ns
        if problem_ns is not None and self._now_ns - problem_ns <= self._hold_ns:
            until = min(until, problem_ns + self._hold_ns)
        return until

    def levels(self, channels=()):
        """
        Return [(source, level)] of :meth:`statuses` without building the statuses.

        Called on every comparator output: the list is kept until new data
        or the clock passing a timeout can change a level (the caller must
        not modify it).
        """
        cache = self._levels_cache
        if cache is not None and cache[0] == channels and self._now_ns is not None and \
                self._now_ns <= cache[1]:
            return cache[2]
        out = [('sensor_health/speed', self._level(self._speed_ns, self._speed_problem_ns))]
        until = self._until(self._speed_ns, self._speed_problem_ns)
        empty = {'last_ns': None, 'problem_ns': None}
        sources = self._sources
        for name in channels or tuple(self._channels):
            ch = self._channels.get(name, empty)
            source = sources.get(name)
            if source is None:
                source = sources[name] = f'sensor_health/{name}'
            out.append((source, self._level(ch['last_ns'], ch['problem_ns'])))
            until = min(until, self._until(ch['last_ns'], ch['problem_ns']))
        self._levels_cache = (channels, until, out)
        return out

    def speed_status(self):
        """Return the 'sensor_health/speed' AlarmStatus."""
        level = self._level(self._speed_ns, self._speed_problem_ns)
        message = {STALE: 'no speed data', WARN: 'bad speed samples', OK: 'ok'}[level]
        return AlarmStatus('sensor_health/speed', level, message,
                           {k: str(v) for k, v in self.speed.items()})

    def channel_status(self, name):
        """Return the 'sensor_health/<name>' AlarmStatus of one vibration channel."""
        ch = self._channels.get(name, {'last_ns': None, 'problem_ns': None})
        level = self._level(ch['last_ns'], ch['problem_ns'])
        message = {STALE: 'no vibration data', WARN: ch.get('problem', ''), OK: 'ok'}[level]
        values = {k: str(ch.get(k, 0)) for k in _COUNTERS}
        values.update({k: str(v) for k, v in self.stream.items()})
        return AlarmStatus(f'sensor_health/{name}', level, message, values)

    def counters(self, name):
        """Problem counts of vibration channel ``name``: dict of int with the _COUNTERS keys."""
        ch = self._channels.get(name, {})
        return {k: ch.get(k, 0) for k in _COUNTERS}

    def statuses(self, channels=()):
        """Return the 'sensor_health/<name>' AlarmStatus list (speed first, then channels)."""
        return [self.speed_status()] + [self.channel_status(name)
                                        for name in channels or tuple(self._channels)]


class FirstOut:
    """
    First-out indication across alarm sources.

    The first source to reach WARN (alert) and the first to reach ERROR
    (danger) since every source was last OK are remembered until all are
    OK again. STALE does not count as an alarm here.
    """

    def __init__(self):
        """Start with no first-out."""
        self.alert = None
        self.danger = None

    def update(self, statuses):
        """Update from the current AlarmStatus list (in priority order)."""
        self.update_levels([(s.source, s.level) for s in statuses])

    def update_levels(self, levels):
        """Update from the current (source, level) pairs (in priority order)."""
        active = [(source, level) for source, level in levels if level in (WARN, ERROR)]
        if not active:
            self.alert = self.danger = None
            return
        if self.alert is None:
            self.alert = active[0][0]
        if self.danger is None:
            self.danger = next((source for source, level in active if level == ERROR), None)

    def mark(self, statuses):
        """Add a 'first_out' value ('alert'/'danger'/'alert,danger') to the first-out statuses."""
        for s in statuses:
            tags = [t for t, src in (('alert', self.alert), ('danger', self.danger))
                    if src == s.source]
            if tags:
                s.values['first_out'] = ','.join(tags)
        return statuses
