"""
Sensor health: stale data, NaN/inf, clipped and flat-lined blocks, sample gaps, time going back.

Every problem is counted and reported as a WARN (STALE without data); nothing here
raises on bad data, so a live node keeps going.
"""
from dataclasses import dataclass, field
import math

import numpy as np
from rotor_model.units import NS
from rotor_monitor.records import (
    AlarmLevel,
    AlarmStatus,
    OK,
    SpeedSample,
    STALE,
    VibrationBlock,
    WARN,
)


@dataclass(frozen=True, kw_only=True)
class SensorHealthConfig:
    """
    Sensor health settings (keywords only).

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


@dataclass(kw_only=True)
class BlockCheck:
    """
    Verdict on one vibration block (keywords only).

    ``drop`` do not use it (time backwards / overlap); ``restart`` the
    stream is discontinuous before it (gap, rate or channel change);
    ``bad`` (n_channels,) bool, channels with NaN/inf, clipping or a flat
    line; ``samples`` (n_samples, n_channels) float64 copy with non-finite
    values set to 0 (None for a dropped block).
    """

    drop: bool
    restart: bool
    bad: np.ndarray
    samples: np.ndarray | None


# Problem counts of one vibration channel, in blocks.
_COUNTERS = ('blocks', 'nonfinite_blocks', 'clipped_blocks', 'flat_blocks')


@dataclass
class _Freshness:
    """When one source last sent data and last sent bad data (ns), and what was bad."""

    last_ns: int | None = None
    problem_ns: int | None = None
    problem: str = ''


@dataclass
class _ChannelHealth(_Freshness):
    """A vibration channel's freshness, its status source name and its _COUNTERS."""

    source: str = ''
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(_COUNTERS, 0))


@dataclass(frozen=True)
class _StreamEnd:
    """Where the last accepted block left the stream (ns, samples, Hz, channel names)."""

    stamp_ns: int
    n_samples: int
    sample_rate_hz: float
    channels: tuple[str, ...]

    @property
    def next_ns(self) -> int:
        """Stamp (ns) the next block of a continuous stream carries."""
        return self.stamp_ns + int(round(self.n_samples * 1e9 / self.sample_rate_hz))


@dataclass(frozen=True)
class _KeptLevels:
    """Levels of ``channels`` (:meth:`SensorHealthMonitor.levels`), valid to ``until_ns``."""

    channels: tuple[str, ...]
    until_ns: float
    levels: list[tuple[str, AlarmLevel]]


class SensorHealthMonitor:
    """Counts and reports bad data per vibration channel and for the speed; never raises."""

    def __init__(self, config: SensorHealthConfig = SensorHealthConfig()) -> None:
        """Start with nothing seen (every source STALE)."""
        self.config = config
        self.stream = {'gaps': 0, 'time_backwards': 0, 'restarts': 0, 'malformed': 0}
        self.speed = {'samples': 0, 'nonfinite': 0, 'time_backwards': 0, 'implausible': 0}
        self._channels: dict[str, _ChannelHealth] = {}
        self._speed = _Freshness()
        self._stream_end: _StreamEnd | None = None
        self._now_ns: int | None = None
        # Integer ns (the stamps are ns since 1970, beyond float precision): t - last > floor(T)
        # is t - last > T for integer times.
        self._stale_ns = math.floor(config.stale_timeout_s * NS)
        self._hold_ns = math.floor(config.hold_s * NS)
        self._kept: _KeptLevels | None = None

    def check_block(self, block: VibrationBlock) -> BlockCheck:
        """Return the BlockCheck of a VibrationBlock and count its problems."""
        cfg = self.config
        fs, n = block.sample_rate_hz, block.samples.shape[0]
        self._advance(block.stamp_ns)
        restart = False
        last = self._stream_end
        if last is not None:
            expected = last.next_ns
            tolerance = cfg.gap_samples * 1e9 / fs
            if (block.channels, fs) != (last.channels, last.sample_rate_hz):
                self.stream['restarts'] += 1
                restart = True
            elif block.stamp_ns < expected - tolerance:
                self.stream['time_backwards'] += 1
                return BlockCheck(drop=True, restart=False,
                                  bad=np.zeros(len(block.channels), bool), samples=None)
            elif block.stamp_ns > expected + tolerance:
                self.stream['gaps'] += 1
                restart = True
        self._stream_end = _StreamEnd(block.stamp_ns, n, fs, block.channels)
        rows, nonfinite, clipped, flat = self._sample_problems(block.samples)
        for name, bad_values, bad_clip, bad_flat in zip(
                block.channels, nonfinite.tolist(), clipped.tolist(), flat.tolist()):
            ch = self._channels.get(name)
            if ch is None:
                ch = self._channels[name] = _ChannelHealth(source=f'sensor_health/{name}')
            ch.counts['blocks'] += 1
            problems = []
            for flag, label, key in ((bad_values, 'NaN/inf samples', 'nonfinite_blocks'),
                                     (bad_clip, 'clipped', 'clipped_blocks'),
                                     (bad_flat and not bad_values, 'flat-lined', 'flat_blocks')):
                if flag:
                    ch.counts[key] += 1
                    problems.append(label)
            self._record(ch, block.stamp_ns, data=True, problem=', '.join(problems))
        return BlockCheck(drop=False, restart=restart, bad=nonfinite | clipped | flat,
                          samples=rows.T)

    def _sample_problems(self, samples: np.ndarray) -> tuple[np.ndarray, ...]:
        """
        Return (rows, nonfinite, clipped, flat) of block samples (n, n_channels).

        ``rows`` (n_channels, n) float64 copy, non-finite values set to 0;
        the flags (n_channels,) bool. One max and one min per channel give
        the flat line (peak-to-peak), NaN/inf (they reach the max or min)
        and whether any sample can be at full scale; the samples are counted
        only then.
        """
        cfg = self.config
        # Channel-major copy: a reduction along axis 0 of (n, n_channels) is strided and
        # costs ten times one along contiguous rows.
        rows = np.asarray(samples).T.astype(np.float64, order='C')
        n = rows.shape[1]
        if not n:
            none = np.zeros(rows.shape[0], bool)
            return rows, none, none, ~none
        high, low = rows.max(axis=1), rows.min(axis=1)
        nonfinite = ~(np.isfinite(high) & np.isfinite(low))
        if nonfinite.any():
            rows = np.where(np.isfinite(rows), rows, 0.0)
            high, low = rows.max(axis=1), rows.min(axis=1)
        full_scale = 0.99 * cfg.full_scale_m_s2
        clipped = np.zeros(rows.shape[0], bool)
        reach = np.maximum(high, -low) >= full_scale
        if reach.any():
            at_full_scale = np.count_nonzero(np.abs(rows[reach]) >= full_scale, axis=1)
            clipped[reach] = at_full_scale / n > cfg.clip_fraction
        return rows, nonfinite, clipped, high - low <= cfg.flat_ptp_m_s2

    def check_speed(self, sample: SpeedSample, index: int) -> str:
        """
        Check shaft ``index`` of a SpeedSample and count its problems.

        Return '' when it is usable, else the :attr:`speed` counter that
        rejected it ('nonfinite' or 'time_backwards').
        """
        stamp_ns = sample.stamp_ns
        self.speed['samples'] += 1
        self._advance(stamp_ns)
        if not math.isfinite(sample.velocity_rad_s[index]):
            self.speed_problem(stamp_ns, 'nonfinite')
            return 'nonfinite'
        speed = self._speed
        last_ns = speed.last_ns
        if last_ns is not None and stamp_ns <= last_ns:
            self.speed_problem(stamp_ns, 'time_backwards')
            return 'time_backwards'
        if last_ns is not None and self._now_ns is not None and \
                self._now_ns - last_ns <= self._stale_ns:
            speed.last_ns = stamp_ns  # _record of good data from a fresh source, written out
            return ''
        self._record(speed, stamp_ns, data=True)
        return ''

    def fresh_speeds(self, stamps_ns: list[int], speeds: list[float],
                     channels: tuple[str, ...]) -> int:
        """
        Return how many of the first samples of a run :meth:`check_speed` takes as fresh data.

        ``stamps_ns`` (n,) and the reference shaft's ``speeds`` (n,) rad/s.
        Those finite, later than the last, from a fresh speed source, while
        the kept :meth:`levels` of ``channels`` hold (no level changes);
        :meth:`take_speeds` of them does what check_speed would. Changes nothing.
        """
        kept, now, last_ns = self._kept, self._now_ns, self._speed.last_ns
        if kept is None or kept.channels != channels or last_ns is None or now is None:
            return 0
        stale_ns, until_ns = self._stale_ns, kept.until_ns
        for i, (stamp_ns, speed) in enumerate(zip(stamps_ns, speeds)):
            if stamp_ns > now:
                now = stamp_ns
            if not math.isfinite(speed) or stamp_ns <= last_ns or now - last_ns > stale_ns or \
                    now > until_ns:
                return i
            last_ns = stamp_ns
        return len(stamps_ns)

    def take_speeds(self, stamps_ns: list[int]) -> None:
        """Count the speed samples :meth:`fresh_speeds` counted, as check_speed would."""
        self.speed['samples'] += len(stamps_ns)
        self._advance(stamps_ns[-1])  # increasing stamps: the last is the latest
        self._speed.last_ns = stamps_ns[-1]

    def speed_problem(self, stamp_ns: int, counter: str) -> None:
        """Count a speed sample rejected here or elsewhere (e.g. 'implausible'); raise the WARN."""
        self.speed[counter] += 1
        self._record(self._speed, stamp_ns, data=False, problem=counter)

    def stream_problem(self, counter: str) -> None:
        """Count a problem of the data stream found elsewhere (e.g. 'malformed' records)."""
        self.stream[counter] += 1

    def _record(self, state: _Freshness, stamp_ns: int, *, data: bool,
                problem: str = '') -> None:
        """
        Note data (``data``) and/or a ``problem`` of one source at ``stamp_ns``.

        The one place the kept :meth:`levels` are dropped: a problem, or data
        of a STALE source, can change a level; fresher data of a fresh source
        only moves its staleness later than the kept levels assumed.
        """
        if problem or self._is_stale(state):
            self._kept = None
        if data:
            state.last_ns = stamp_ns
        if problem:
            state.problem_ns, state.problem = stamp_ns, problem

    def _advance(self, stamp_ns: int) -> None:
        """Move the clock to ``stamp_ns`` if later (data stamps and :meth:`tick` alike)."""
        self._now_ns = stamp_ns if self._now_ns is None else max(self._now_ns, stamp_ns)

    @property
    def now_ns(self) -> int | None:
        """Latest time seen (ns): data stamps or the clock given to :meth:`tick`."""
        return self._now_ns

    @property
    def channels(self) -> tuple[str, ...]:
        """Names of the vibration channels seen so far (each has counters and a level)."""
        return tuple(self._channels)

    def tick(self, now_ns: int) -> None:
        """Advance the clock used for staleness (ns of the node clock)."""
        self._advance(now_ns)

    def _is_stale(self, state: _Freshness) -> bool:
        """Whether a source has sent no data for longer than ``stale_timeout_s``."""
        return state.last_ns is None or self._now_ns is None or \
            self._now_ns - state.last_ns > self._stale_ns

    def _level(self, state: _Freshness) -> AlarmLevel:
        """Return STALE / WARN / OK from the last data time and the last problem time."""
        now, last = self._now_ns, state.last_ns
        if now is None or last is None or now - last > self._stale_ns:
            return STALE
        if state.problem_ns is not None and now - state.problem_ns <= self._hold_ns:
            return WARN
        return OK

    def _until(self, state: _Freshness) -> float:
        """Return the latest clock (ns) at which :meth:`_level` surely keeps its value."""
        now, last = self._now_ns, state.last_ns
        if now is None or last is None or now - last > self._stale_ns:
            return math.inf  # STALE until new data, which drops the kept levels
        until = last + self._stale_ns
        if state.problem_ns is not None and now - state.problem_ns <= self._hold_ns:
            until = min(until, state.problem_ns + self._hold_ns)
        return until

    def levels(self, channels: tuple[str, ...] = ()) -> list[tuple[str, AlarmLevel]]:
        """
        Return [(source, level)] of :meth:`statuses` without building the statuses.

        Called on every comparator output: the list is kept until new data
        or the clock passing a timeout can change a level (the caller must
        not modify it).
        """
        kept = self._kept
        if kept is not None and kept.channels == channels and self._now_ns is not None and \
                self._now_ns <= kept.until_ns:
            return kept.levels
        out = [('sensor_health/speed', self._level(self._speed))]
        until = self._until(self._speed)
        for name in channels or tuple(self._channels):
            ch = self._channels.get(name)
            if ch is None:
                out.append((f'sensor_health/{name}', STALE))
                continue
            out.append((ch.source, self._level(ch)))
            until = min(until, self._until(ch))
        self._kept = _KeptLevels(channels, until, out)
        return out

    def speed_status(self) -> AlarmStatus:
        """Return the 'sensor_health/speed' AlarmStatus."""
        level = self._level(self._speed)
        message = {STALE: 'no speed data', WARN: 'bad speed samples', OK: 'ok'}[level]
        return AlarmStatus('sensor_health/speed', level, message,
                           {k: str(v) for k, v in self.speed.items()})

    def channel_status(self, name: str) -> AlarmStatus:
        """Return the 'sensor_health/<name>' AlarmStatus of one vibration channel."""
        ch = self._channels.get(name) or _ChannelHealth()
        level = self._level(ch)
        message = {STALE: 'no vibration data', WARN: ch.problem, OK: 'ok'}[level]
        values = {k: str(v) for k, v in ch.counts.items()}
        values.update({k: str(v) for k, v in self.stream.items()})
        return AlarmStatus(f'sensor_health/{name}', level, message, values)

    def counters(self, name: str) -> dict[str, int]:
        """Problem counts of vibration channel ``name``: dict of int with the _COUNTERS keys."""
        ch = self._channels.get(name)
        return dict(ch.counts) if ch is not None else dict.fromkeys(_COUNTERS, 0)

    def statuses(self, channels: tuple[str, ...] = ()) -> list[AlarmStatus]:
        """Return the 'sensor_health/<name>' AlarmStatus list (speed first, then channels)."""
        return [self.speed_status()] + [self.channel_status(name)
                                        for name in channels or tuple(self._channels)]
