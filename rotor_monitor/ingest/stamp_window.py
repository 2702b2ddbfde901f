"""
Plausible time stamps: a record stamped far from the clock is rejected and counted.

One vibration block stamped +1e6 s would otherwise move every monitor's
notion of "now" a million seconds ahead: all later data looks late and is
dropped, and every source goes STALE. :class:`StampWindow` keeps a
reference time and rejects a record whose stamp lies more than
``window_s`` ahead of it (``future_stamp``) or behind it (``past_stamp``),
counting each per topic.

The reference is the clock where there is one (the node clock, or the
recording time of a replay, given to :meth:`StampWindow.tick`) plus a
learnt offset, else the latest accepted stamp. A source whose time base
really moved (a DAQ with its own clock, a recording of a replay) sends
``settle`` records in a row that agree with each other within the window:
the reference then follows them (``time_jumps``) and they are used from the
next record on. Records in between that fit the reference reset the count,
so sporadic far-off stamps among good ones never move it. Pure Python, no
ROS.
"""
from dataclasses import dataclass, field

from rotor_model.errors import ConfigError
from rotor_model.units import NS

FUTURE = 'future_stamp'
PAST = 'past_stamp'
JUMPS = 'time_jumps'
KINDS = (FUTURE, PAST, JUMPS)


@dataclass(frozen=True)
class StampWindowConfig:
    """
    Settings of a StampWindow.

    ``window_s`` how far (s) a stamp may lie from the reference time;
    ``settle`` consecutive mutually consistent far-off records after which
    the reference follows them.
    """

    window_s: float = 60.0
    settle: int = 20

    def __post_init__(self) -> None:
        """Refuse a window or settle count that cannot work (names the field)."""
        if not 0.0 < self.window_s < 1e9:
            raise ConfigError(f'stamp window_s={self.window_s!r}, allowed (0, 1e9) s')
        if not 1 <= self.settle <= 1_000_000:
            raise ConfigError(f'stamp window settle={self.settle!r}, allowed 1..1000000')


@dataclass
class StampWindow:
    """
    Accept or reject record stamps (integer ns) against a reference time.

    ``counts`` topic -> {kind: n} for the KINDS; :meth:`check` returns ''
    for an accepted stamp, else the kind of rejection.
    """

    config: StampWindowConfig = StampWindowConfig()
    counts: dict = field(default_factory=dict)
    clock_ns: int | None = None
    offset_ns: int = 0
    last_ns: int | None = None
    _candidate_ns: int | None = None
    _run: int = 0
    _window_ns: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Take the window (ns) once: every record is checked against it."""
        self._window_ns = int(self.config.window_s * NS)

    def tick(self, clock_ns: int) -> None:
        """Set the clock (ns); 0 or less means no clock yet (sim time before /clock)."""
        if clock_ns > 0:
            self.clock_ns = int(clock_ns)

    def reference_ns(self) -> int | None:
        """Return the time (ns) stamps are compared with, None before anything is known."""
        if self.clock_ns is not None:
            return self.clock_ns + self.offset_ns
        return self.last_ns

    def check(self, topic: str, stamp_ns: int) -> str:
        """Return '' if ``stamp_ns`` is plausible (and remember it), else the rejection kind."""
        stamp_ns = int(stamp_ns)
        # reference_ns() and _accept() written out on this path: it runs for every record.
        clock, last = self.clock_ns, self.last_ns
        reference = last if clock is None else clock + self.offset_ns
        window_ns = self._window_ns
        deviation = 0 if reference is None else stamp_ns - reference
        if -window_ns <= deviation <= window_ns:
            if self._run:
                self._candidate_ns, self._run = None, 0
            if last is None or stamp_ns > last:
                self.last_ns = stamp_ns
            return ''
        counts = self.counts.setdefault(topic, dict.fromkeys(KINDS, 0))
        if self._candidate_ns is not None and abs(deviation - self._candidate_ns) <= window_ns:
            self._run += 1
        else:
            self._candidate_ns, self._run = deviation, 1
        if self._run >= self.config.settle:
            # The time base moved: follow it (the clock keeps its offset from now on).
            counts[JUMPS] += 1
            if self.clock_ns is not None:
                self.offset_ns += deviation
            self._accept(stamp_ns)
            return ''
        kind = FUTURE if deviation > 0 else PAST
        counts[kind] += 1
        return kind

    def accepted(self, stamps_ns: list[int], clocks_ns: list[int] | None = None) -> int:
        """
        Return how many of the first stamps of a run :meth:`check` would accept (changes nothing).

        ``stamps_ns`` (n,) int; ``clocks_ns`` (n,) the clock given to
        :meth:`tick` before each check (> 0), None: the clock stays.
        :meth:`take` of those does what the ticks and checks would.
        """
        clock, last, window_ns = self.clock_ns, self.last_ns, self._window_ns
        offset = self.offset_ns
        for i, stamp_ns in enumerate(stamps_ns):
            if clocks_ns is not None:
                clock = clocks_ns[i]
                if clock <= 0:
                    return i
            reference = last if clock is None else clock + offset
            if reference is not None and not -window_ns <= stamp_ns - reference <= window_ns:
                return i
            if last is None or stamp_ns > last:
                last = stamp_ns
        return len(stamps_ns)

    def take(self, stamps_ns: list[int], clocks_ns: list[int] | None = None) -> None:
        """Tick and check the stamps :meth:`accepted` counted, as tick and check would."""
        if clocks_ns is not None:
            self.clock_ns = int(clocks_ns[-1])
        self._candidate_ns, self._run = None, 0
        latest = int(max(stamps_ns))
        if self.last_ns is None or latest > self.last_ns:
            self.last_ns = latest

    def _accept(self, stamp_ns: int) -> None:
        self._candidate_ns, self._run = None, 0
        last = self.last_ns
        if last is None or stamp_ns > last:
            self.last_ns = stamp_ns

    def describe(self, kind: str, topic: str, stamp_ns: int) -> str:
        """Return the one-line reason of a rejection: topic, stamp, reference time, window."""
        known = self.reference_ns()
        reference = stamp_ns if known is None else known
        where = 'ahead of' if kind == FUTURE else 'behind'
        return (f'{topic}: header.stamp {stamp_ns * 1e-9:.3f} s is '
                f'{abs(stamp_ns - reference) * 1e-9:.3g} s {where} the reference time '
                f'{reference * 1e-9:.3f} s; allowed within {self.config.window_s:g} s ({kind})')
