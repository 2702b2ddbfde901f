"""
Running speed against the predicted critical speeds and their API 684 separation margins.

The margin is a percentage of the running speed (:func:`separation_pct`). Inside a
margin the level is WARN; ERROR when the machine dwells there: more than
``dwell_time_s`` inside while quasi-steady (speed rate below ``steady_rate_rpm_s``,
robust estimate over 1 s, :class:`~rotor_monitor.alarms.speed_rate.SpeedRate`), or
inside longer than ``max_inside_time_s`` at any rate. A pass (entry on one side, exit
on the other) is reported as an event; a sweep through a wide margin is no trip.
"""
import bisect
from collections.abc import Sequence
from dataclasses import dataclass
import math

from rotor_model.errors import ConfigError
from rotor_model.results import CriticalSpeed
from rotor_model.units import NS
from rotor_monitor.alarms.common import fmt
from rotor_monitor.alarms.critical_bands import (
    band_edges,
    CriticalBand,
    quiet_pending,
    QuietBounds,
    QuietLimits,
    Stay,
)
from rotor_monitor.alarms.speed_rate import SpeedRate
from rotor_monitor.records import (
    AlarmEvent,
    AlarmLevel,
    AlarmStatus,
    ERROR,
    LEVEL_NAMES,
    OK,
    STALE,
    WARN,
)


def separation_pct(rpm: float, critical_rpm: float) -> float:
    """
    Return the separation (%) of a critical speed from the running speed, API 684 style.

    (N - N_c) / N * 100: the margin is a percentage of the running speed N,
    as API 684 states it for the operating range, so N is inside a margin m
    when N_c / (1 + m) <= N <= N_c / (1 - m). Positive above the critical;
    -inf when the shaft is not turning forward.
    """
    return (rpm - critical_rpm) / rpm * 100.0 if rpm > 0 else -math.inf


@dataclass(frozen=True, kw_only=True)
class CriticalSpeedConfig:
    """
    Critical-speed proximity settings (keywords only).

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

    def __post_init__(self) -> None:
        """Reject settings the dwell logic cannot use, naming the field."""
        if not self.steady_rate_rpm_s >= 0.0:
            raise ConfigError(f'steady_rate_rpm_s={self.steady_rate_rpm_s}, must be >= 0 rpm/s')
        if not self.max_inside_time_s > 0.0:
            raise ConfigError(f'max_inside_time_s={self.max_inside_time_s}, must be > 0 s')
        if not self.dwell_time_s >= 0.0:
            raise ConfigError(f'dwell_time_s={self.dwell_time_s}, must be >= 0 s')
        if not self.hysteresis_pct >= 0.0:
            raise ConfigError(f'hysteresis_pct={self.hysteresis_pct}, must be >= 0 % of the '
                              'critical speed')


class CriticalSpeedMonitor:
    """
    Running speed of the reference shaft against the predicted critical speeds.

    Feed :meth:`update` with (stamp_ns, rpm); it returns the AlarmEvent list
    of that step. :meth:`status` gives the 'critical_speed' AlarmStatus.
    Inside a margin the level is WARN; it becomes ERROR (a dwell) when the
    quasi-steady time inside (speed rate below ``steady_rate_rpm_s``)
    exceeds ``dwell_time_s``, or the whole time inside exceeds
    ``max_inside_time_s``. Only the bands near the speed are stepped (the
    others cannot change state), so many critical speeds cost little; a
    sample that crosses no band edge and trips nothing is a quiet step
    that touches no band at all (most samples of a 100 Hz tach).
    """

    SOURCE = 'critical_speed'

    def __init__(self, config: CriticalSpeedConfig = CriticalSpeedConfig()) -> None:
        """Start with no critical speeds and no speed (STALE)."""
        self.config = config
        self._bands: list[CriticalBand] = []
        # The stays inside a margin by band index: these bands are stepped whatever the speed.
        self._stays: dict[int, Stay] = {}
        self._order: list[int] = []
        self._sorted_rpm: list[float] = []
        self._reach = 0.0
        # Sorted speeds (rpm) where a band's state can change (see band_edges); None: no quiet
        # steps (a margin the edges cannot describe).
        self._edges: list[float] | None = []
        # Every band inside its margin has a stay (a full step ran since the bands changed).
        self._settled = False
        # Quasi-steady time (ns) of the quiet steps since the last full step, not yet added to
        # the stays inside (the same for each of them), and what the quiet steps test
        # (QuietLimits of the stays; None: to be taken again).
        self._pending_steady_ns = 0
        self._limits: QuietLimits | None = None
        self._last_ns: int | None = None
        self._last_rpm = math.nan
        self._stale = True
        self.rate = SpeedRate()
        self._bounds = QuietBounds(config.dwell_time_s * NS, config.max_inside_time_s * NS,
                                   config.off_delay_s * NS, config.max_acceleration_rpm_s)
        self.implausible = 0
        self.last_event = ''

    def set_critical_speeds(self, critical_speeds: list[CriticalSpeed]) -> None:
        """Replace the watched critical speeds (list of rotor_model.results.CriticalSpeed)."""
        default = self.config.default_margin_pct
        self._bands = [CriticalBand(c, c.required_margin_pct if c.required_margin_pct > 0
                                    else default) for c in critical_speeds]
        self._clear_stays()
        self._order = sorted(range(len(self._bands)), key=lambda i: self._bands[i].critical.rpm)
        self._sorted_rpm = [self._bands[i].critical.rpm for i in self._order]
        # A band can only be entered within this fraction of the speed (largest margin).
        self._reach = max((b.margin_pct for b in self._bands), default=0.0) / 100.0 + 1e-9
        self._edges = band_edges(self._bands, self.config.hysteresis_pct)
        self._settled = False

    @property
    def passing(self) -> bool:
        """Return True while the speed is inside any critical-speed margin."""
        return bool(self._stays)

    @property
    def level(self) -> AlarmLevel:
        """STALE without recent speed, else ERROR after a dwell, WARN inside a margin, OK."""
        if self._stale:
            return STALE
        if not self._stays:
            return OK
        for stay in self._stays.values():
            if stay.tripped:
                return ERROR
        return WARN

    def update(self, stamp_ns: int, rpm: float) -> list[AlarmEvent]:
        """Advance with one plausible speed; return the AlarmEvent list of this step."""
        events: list[AlarmEvent] = []
        last_ns = self._last_ns
        if last_ns is not None and stamp_ns <= last_ns:
            return events
        if last_ns is not None and not self._stale:
            rate = abs(rpm - self._last_rpm) / ((stamp_ns - last_ns) / NS)
            if rate > self.config.max_acceleration_rpm_s:
                self.implausible += 1
                return events
        was_stale = self._stale
        self._stale = False
        if was_stale:
            self.rate.reset()
        self.rate.append(stamp_ns, rpm)
        cfg = self.config
        # One rate for every band of this step; NaN (no rate yet) counts as steady: the safe side.
        steady = not abs(self.rate.rpm_s) >= cfg.steady_rate_rpm_s
        if not was_stale and self._settled and self._quiet_steps((stamp_ns,), (rpm,), (steady,)):
            self._last_ns, self._last_rpm = stamp_ns, rpm
            return events
        before = STALE if was_stale else self.level
        self._add_pending_steady()
        last_rpm = self._last_rpm
        for i in self._candidates(rpm, was_stale):
            band = self._bands[i]
            critical = band.critical.rpm
            offset_pct = separation_pct(rpm, critical)
            stay = self._stays.get(i)
            if stay is None:
                # Outside its margin and not passed since the last sample: nothing changes
                # (the common case, so it is not stepped).
                if abs(offset_pct) > band.margin_pct and not (
                        not was_stale and (last_rpm - critical) * (rpm - critical) < 0):
                    continue
                events.extend(self._outside(i, stamp_ns, rpm, offset_pct, was_stale))
            elif abs(offset_pct) <= band.margin_pct + cfg.hysteresis_pct:
                stay.outside_since_ns = None
                if steady and last_ns is not None:  # always set: a stay began at an earlier sample
                    stay.steady_ns += stamp_ns - last_ns
                if not stay.tripped and (stay.steady_ns >= self._bounds.dwell_ns or
                                         stamp_ns - stay.entry_ns >= self._bounds.max_inside_ns):
                    events.append(self._trip(band, stay, stamp_ns))
            else:
                events.extend(self._leaving(i, stay, stamp_ns, rpm, offset_pct))
        self._last_ns, self._last_rpm = stamp_ns, rpm
        self._settled = True
        if self.level != before:
            events.append(self._level_event(stamp_ns))
        return events

    def quiet_run(self, stamps_ns: list[int], rpm: list[float]) -> int:
        """
        Take the first speeds of a run that :meth:`update` takes as quiet steps; return how many.

        ``stamps_ns`` (n,) increasing, ``rpm`` (n,). Those taken gave no
        event, no level change, none implausible, as update for each; feed
        the next one to update.
        """
        if self._stale or not self._settled:
            return 0
        state = self.rate.state()
        rates = self.rate.extend(stamps_ns, rpm)
        if rates is None:
            return 0
        steady_rate = self.config.steady_rate_rpm_s
        quiet = self._quiet_steps(stamps_ns, rpm, [not abs(r) >= steady_rate for r in rates])
        if quiet < len(stamps_ns):  # the rate of those taken only
            self.rate.restore(state)
            if quiet:
                self.rate.extend(stamps_ns[:quiet], rpm[:quiet])
        if quiet:
            self._last_ns, self._last_rpm = stamps_ns[quiet - 1], rpm[quiet - 1]
        return quiet

    def _quiet_steps(self, stamps_ns: Sequence[int], rpm: Sequence[float],
                     steady: Sequence[bool]) -> int:
        """
        Take the first steps that change no band's state (:func:`quiet_pending`); return how many.

        The common step at 100 Hz. Their quasi-steady time is kept in
        ``_pending_steady_ns`` for every stay inside until the next full step.
        """
        if self._edges is None or self._last_ns is None:
            return 0
        limits = self._limits
        if limits is None:
            limits = self._limits = QuietLimits.of(self._stays.values())
        quiet, self._pending_steady_ns = quiet_pending(
            self._edges, self._bounds, limits, self._last_ns, self._last_rpm,
            self._pending_steady_ns, stamps_ns, rpm, steady)
        return quiet

    def _add_pending_steady(self) -> None:
        """Add the quiet steps' quasi-steady time to each stay inside (before a stay is read)."""
        if self._pending_steady_ns:
            for stay in self._stays.values():
                if stay.outside_since_ns is None:
                    stay.steady_ns += self._pending_steady_ns
            self._pending_steady_ns = 0
        self._limits = None

    def _clear_stays(self) -> None:
        """Forget every stay (bands replaced, or the speed went STALE)."""
        self._stays = {}
        self._pending_steady_ns = 0
        self._limits = None

    def _candidates(self, rpm: float, was_stale: bool) -> list[int]:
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
        if not self._stays:
            return sorted(near)
        return sorted(self._stays.keys() | near)

    def _outside(self, index: int, stamp_ns: int, rpm: float, offset_pct: float,
                 was_stale: bool) -> list[AlarmEvent]:
        """Step band ``index`` while outside its margin: a pass between samples or an entry."""
        band = self._bands[index]
        side = 1 if offset_pct > 0 else -1
        if abs(offset_pct) > band.margin_pct:
            # Both samples outside the margin but on either side: passed between them.
            kind = 'run-up' if side > 0 else 'coast-down'
            return [self._event(stamp_ns, WARN, 'critical_pass',
                                f'{kind} through critical speed {band.label()} between '
                                'two speed samples')]
        # After a stale gap the side it came from is unknown.
        last_side = 1 if self._last_rpm > band.critical.rpm else -1
        entry_side = 0 if was_stale or math.isnan(self._last_rpm) else last_side
        self._stays[index] = Stay(entry_ns=stamp_ns, entry_rpm=rpm, entry_side=entry_side)
        return []

    def _trip(self, band: CriticalBand, stay: Stay, stamp_ns: int) -> AlarmEvent:
        """Return the dwell event of ``band`` (quasi-steady or whole time inside)."""
        cfg = self.config
        stay.tripped = True
        if stay.steady_ns >= self._bounds.dwell_ns:
            return self._event(stamp_ns, ERROR, 'critical_dwell',
                               f'dwelling {stay.steady_ns / NS:.1f} s quasi-steady '
                               f'(|dN/dt| < {cfg.steady_rate_rpm_s:g} rpm/s) within '
                               f'{band.margin_pct:.1f} % of critical speed {band.label()}')
        return self._event(stamp_ns, ERROR, 'critical_dwell',
                           f'inside {band.margin_pct:.1f} % of critical speed '
                           f'{band.label()} for {(stamp_ns - stay.entry_ns) / NS:.1f} s '
                           f'(max_inside_time_s {cfg.max_inside_time_s:g} s)')

    def _leaving(self, index: int, stay: Stay, stamp_ns: int, rpm: float,
                 offset_pct: float) -> list[AlarmEvent]:
        """Step band ``index`` beyond margin + hysteresis: exit after ``off_delay_s``."""
        band, cfg = self._bands[index], self.config
        side = 1 if offset_pct > 0 else -1
        if stay.outside_since_ns is None:
            stay.outside_since_ns = stamp_ns
        if stamp_ns - stay.outside_since_ns < cfg.off_delay_s * NS:
            return []
        duration_s = (stamp_ns - stay.entry_ns) / NS
        if stay.entry_side and side != stay.entry_side:
            kind = 'run-up' if side > 0 else 'coast-down'
            rate = abs(rpm - stay.entry_rpm) / max(duration_s, 1e-9)
            text = (f'{kind} through critical speed {band.label()} in {duration_s:.1f} s '
                    f'({rate:.0f} rpm/s)')
            event = self._event(stamp_ns, WARN if not stay.tripped else ERROR, 'critical_pass',
                                text)
        else:
            event = self._event(stamp_ns, WARN, 'critical_approach',
                                f'left the margin of critical speed {band.label()} after '
                                f'{duration_s:.1f} s without passing it')
        del self._stays[index]
        return [event]

    def _event(self, stamp_ns: int, level: AlarmLevel, kind: str, message: str) -> AlarmEvent:
        """Return an AlarmEvent of this source and remember it for the status."""
        self.last_event = message
        return AlarmEvent(stamp_ns, self.SOURCE, level, kind, message)

    def _level_event(self, stamp_ns: int) -> AlarmEvent:
        """Return the level-change event after a step."""
        return AlarmEvent(stamp_ns, self.SOURCE, self.level, 'level',
                          f'critical_speed {LEVEL_NAMES[self.level]}: {self.status().message}')

    def tick(self, now_ns: int) -> list[AlarmEvent]:
        """Turn STALE when no speed came for ``stale_timeout_s``; return events."""
        if self._stale or self._last_ns is None:
            self._stale = True
            return []
        if now_ns - self._last_ns <= self.config.stale_timeout_s * NS:
            return []
        self._stale = True
        self._clear_stays()
        self.rate.reset()
        return [AlarmEvent(now_ns, self.SOURCE, STALE, 'level',
                           f'no speed for {(now_ns - self._last_ns) / NS:.1f} s')]

    def status(self) -> AlarmStatus:
        """Return the 'critical_speed' AlarmStatus (worst band named in the message)."""
        self._add_pending_steady()
        rpm = self._last_rpm
        values = {'speed_rpm': fmt(rpm), 'speed_hz': fmt(rpm / 60.0, 2),
                  'speed_rate_rpm_s': fmt(self.rate.rpm_s),
                  'implausible_speed_samples': str(self.implausible),
                  'last_event': self.last_event}
        nearest = min(self._bands, key=lambda b: abs(rpm - b.critical.rpm), default=None)
        if nearest is not None and math.isfinite(rpm):
            c = nearest.critical
            values.update({
                'nearest_critical_rpm': fmt(c.rpm), 'nearest_mode': str(c.mode_index),
                'separation_pct': fmt(separation_pct(rpm, c.rpm)),
                'required_margin_pct': fmt(nearest.margin_pct)})
        level = self.level
        inside = [(self._bands[i], stay) for i, stay in sorted(self._stays.items())]
        if level == STALE or self._last_ns is None:
            message = 'no speed data'
        elif inside:
            worst, stay = max(inside, key=lambda b: (b[1].tripped, -abs(rpm - b[0].critical.rpm)))
            inside_s = (self._last_ns - stay.entry_ns) / NS
            what = 'dwelling' if stay.tripped else 'inside'
            message = (f'{what} {worst.margin_pct:.1f} % margin of critical speed '
                       f'{worst.label()} for {inside_s:.1f} s '
                       f'({stay.steady_ns / NS:.1f} s quasi-steady)')
        else:
            message = 'clear of all critical speeds'
        return AlarmStatus(self.SOURCE, level, message, values)
