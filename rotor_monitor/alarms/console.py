"""
What an operator sees of the ``alarms`` and ``vibration/overall`` topics.

:class:`AlarmBoard` is the state (no ROS): fed decoded statuses, it
returns the level changes (:class:`LevelChange`) and keeps the first-out
source, the nearest critical speed and the STALE periods of every source,
so ``rotor-monitor alarms`` (:mod:`rotor_monitor.commands.alarms`), ``up`` and
``demo`` print the same lines and the same summary. :func:`render` draws
it with rich; :func:`watch` subscribes a node (rclpy imported there only).
"""
from collections import deque
from dataclasses import dataclass
import math
import sys
from typing import Any, Callable, Optional, TextIO

from rotor_model.units import NS
from rotor_monitor.records import (
    AlarmStatus,
    ERROR,
    LEVEL_NAMES,
    OK,
    OverallLevel,
    STALE,
    WARN,
)

# Colour of each level (OK, WARN, ERROR, STALE), as an annunciator panel shows them.
LEVEL_STYLES = ('green', 'bold yellow', 'bold white on red', 'magenta')
# Events kept for the scrolling log of the console.
EVENT_LINES = 12


@dataclass
class LevelChange:
    """
    One level change (or critical-speed event) of an alarm source.

    ``stamp_ns`` the alarm array's header stamp (node clock, ns); ``level``
    the new level (records OK..STALE; None for an event that is not a
    level change); ``speed_rpm`` the reference shaft speed then ('' when
    unknown).
    """

    stamp_ns: int
    source: str
    level: Optional[int]
    message: str
    speed_rpm: str = ''


@dataclass
class StalePeriods:
    """STALE periods of one source: ``count``, ``total_s`` and ``longest_s`` (seconds)."""

    count: int = 0
    total_s: float = 0.0
    longest_s: float = 0.0
    since_ns: Optional[int] = None

    def close(self, stamp_ns: int) -> None:
        """End the open period at ``stamp_ns`` (no-op when none is open)."""
        if self.since_ns is None:
            return
        length = max(stamp_ns - self.since_ns, 0) / NS
        self.total_s += length
        self.longest_s = max(self.longest_s, length)
        self.since_ns = None


class AlarmBoard:
    """
    What an operator screen keeps of the ``alarms`` and ``vibration/overall`` topics.

    Feed :meth:`on_alarms` with ``decode_alarms`` results and :meth:`on_overall`
    with ``decode_overall`` results. A source that starts STALE (no data yet,
    as every comparator source does) does not count as a STALE period; a
    source that turns STALE after having been live does, until it leaves
    STALE (or :meth:`finish`).
    """

    def __init__(self) -> None:
        """Start with nothing seen."""
        self.statuses: dict[str, AlarmStatus] = {}
        self.overall: dict[str, OverallLevel] = {}
        # (source, level, stamp ns) of the first source that alarmed, None while all is well
        self.first_out: Optional[tuple[str, int, Optional[int]]] = None
        self.events: deque[LevelChange] = deque(maxlen=EVENT_LINES)
        self.stale: dict[str, StalePeriods] = {}
        self.changes = 0
        self.worst: dict[str, int] = {}
        self.last_stamp_ns: Optional[int] = None
        self.malformed = 0
        self._last_event = ''

    def on_alarms(self, stamp_ns: int, statuses: list) -> list:
        """Take one decoded ``alarms`` array; return its LevelChange list (events included)."""
        self.last_stamp_ns = stamp_ns
        changes = []
        for status in statuses:
            before = self.statuses.get(status.source)
            self.statuses[status.source] = status
            rpm = status.values.get('speed_rpm', '')
            if before is None or before.level != status.level:
                changes.append(LevelChange(stamp_ns, status.source, status.level,
                                           status.message, rpm))
                self._stale_step(status.source, before, status.level, stamp_ns)
                self.worst[status.source] = max(self.worst.get(status.source, status.level),
                                                status.level, key=SEVERITY.index)
                if status.level in (WARN, ERROR) and self.first_out is None:
                    self.first_out = (status.source, status.level, stamp_ns)
            event = status.values.get('last_event', '')
            if status.source == 'critical_speed' and event and event != self._last_event:
                self._last_event = event
                changes.append(LevelChange(stamp_ns, status.source, None, event, rpm))
        if not any(s.level in (WARN, ERROR) for s in self.statuses.values()):
            self.first_out = None  # all OK (or STALE) again: the next alarm is first out
        self._mark_first_out()
        self.changes += sum(c.level is not None for c in changes)
        self.events.extend(changes)
        return changes

    def _mark_first_out(self) -> None:
        """Prefer the comparator's own first-out mark (it sees every step, we see arrays)."""
        for status in self.statuses.values():
            if 'alert' in status.values.get('first_out', '').split(','):
                if self.first_out is None or self.first_out[0] != status.source:
                    self.first_out = (status.source, status.level, self.last_stamp_ns)
                return

    def _stale_step(self, source: str, before, level: int, stamp_ns: int) -> None:
        """Open or close the STALE period of ``source`` on a level change."""
        periods = self.stale.setdefault(source, StalePeriods())
        if level == STALE and before is not None:
            periods.count += 1
            periods.since_ns = stamp_ns
        elif level != STALE:
            periods.close(stamp_ns)

    def on_overall(self, levels: list) -> None:
        """Take one decoded ``vibration/overall`` list of OverallLevel."""
        for level in levels:
            self.overall[level.sensor] = level

    def finish(self, stamp_ns: Optional[int] = None) -> None:
        """Close the STALE periods still open (at ``stamp_ns``, default the last array)."""
        end = self.last_stamp_ns if stamp_ns is None else stamp_ns
        if end is None:
            return
        for periods in self.stale.values():
            periods.close(end)

    def nearest_critical(self) -> str:
        """Return 'mode M at R rpm: S % away (margin required P %)' or '' without one."""
        status = self.statuses.get('critical_speed')
        values = status.values if status is not None else {}
        if 'nearest_critical_rpm' not in values:
            return ''
        return (f'mode {values.get("nearest_mode", "?")} at {values["nearest_critical_rpm"]} rpm: '
                f'{values.get("separation_pct", "?")} % away at {values.get("speed_rpm", "?")} '
                f'rpm (margin required {values.get("required_margin_pct", "?")} %)')

    def stale_summary(self) -> list:
        """Return one line per source that was STALE after being live: count, total, longest."""
        return [f'{source}: STALE {p.count} time{"s" if p.count != 1 else ""}, '
                f'{p.total_s:.1f} s in all, longest {p.longest_s:.1f} s'
                for source, p in sorted(self.stale.items()) if p.count]


# Summary order of the levels, least severe first (records: OK 0, WARN 1, ERROR 2, STALE 3).
SEVERITY = (OK, STALE, WARN, ERROR)


def clock_text(stamp_ns: int, start_ns: Optional[int] = None) -> str:
    """Return a stamp as 'HH:MM:SS.s' UTC, or seconds since ``start_ns`` ('  12.3 s')."""
    if start_ns is not None:
        return f'{(stamp_ns - start_ns) / NS:6.1f} s'
    seconds = (stamp_ns / NS) % 86400.0
    return f'{int(seconds // 3600):02d}:{int(seconds % 3600 // 60):02d}:{seconds % 60:04.1f}'


def format_change(change: LevelChange, start_ns: Optional[int] = None) -> str:
    """Return the one log line of a LevelChange: time, level, source, speed, message."""
    when = clock_text(change.stamp_ns, start_ns)
    speed = f' at {change.speed_rpm} rpm' if change.speed_rpm else ''
    if change.level is None:
        return f'[{when}] EVENT {change.message}'
    return f'[{when}] {LEVEL_NAMES[change.level]:5s} {change.source}{speed}: {change.message}'


def render(board: AlarmBoard, title: str = 'alarms') -> Any:
    """Return the console view of ``board`` (a rich renderable: tables and the event log)."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text
    head = Text(title, style='bold')
    if board.first_out is not None:
        source, level, stamp_ns = board.first_out
        head.append('   first out: ')
        head.append(f'{source} {LEVEL_NAMES[level]}', style=LEVEL_STYLES[level])
        if stamp_ns is not None:
            head.append(f' at {clock_text(stamp_ns)}')
    nearest = board.nearest_critical()
    parts: list[Any] = [head, Text(f'nearest critical: {nearest}' if nearest else
                        'nearest critical: none known yet')]
    sources = Table(expand=True)
    for column in ('source', 'level', 'message'):
        sources.add_column(column, overflow='fold')
    for source, status in board.statuses.items():
        sources.add_row(source, Text(LEVEL_NAMES[status.level],
                                     style=LEVEL_STYLES[status.level]), status.message)
    if not board.statuses:
        sources.add_row('(waiting for the alarms topic)', '', '')
    parts.append(sources)
    if board.overall:
        overall = Table(title='overall vibration', expand=True)
        for column in ('sensor', 'level', 'velocity RMS mm/s', '1x peak mm/s', 'speed rpm'):
            overall.add_column(column, justify='left' if column in ('sensor', 'level')
                               else 'right')
        for sensor, row in board.overall.items():
            overall.add_row(sensor, Text(LEVEL_NAMES[row.level], style=LEVEL_STYLES[row.level]),
                            _number(row.velocity_rms_mm_s, 2),
                            _number(row.amplitude_1x_mm_s, 2), _number(row.speed_rpm, 0))
        parts.append(overall)
    parts.append(Text('events:', style='bold'))
    parts.extend(Text(format_change(c), style=LEVEL_STYLES[c.level] if c.level is not None
                      else 'cyan') for c in board.events)
    return Group(*parts)


def _number(value: float, digits: int) -> str:
    """Return a value with ``digits`` decimals, '-' for NaN."""
    return f'{value:.{digits}f}' if math.isfinite(value) else '-'


def ros_namespace(text: str) -> str:
    """Return ``text`` as an absolute ROS namespace ('' stays ''); RotorModelError if invalid."""
    from rclpy.exceptions import NameValidationException
    from rclpy.validate_namespace import validate_namespace
    from rotor_model.errors import RotorModelError
    if not text:
        return ''
    namespace = text if text.startswith('/') else '/' + text
    try:
        validate_namespace(namespace)
    except NameValidationException as exc:
        raise RotorModelError(f'--namespace {text!r}: {" ".join(str(exc).split())}') from None
    return namespace


def change_printer_node(namespace: str = '', out: Optional[TextIO] = None) -> Any:
    """
    Return a node printing each alarm level change and event of ``namespace`` as one line.

    For ``rotor-monitor up``: add it to the suite's executor.
    """
    import rclpy
    node = rclpy.create_node('alarm_printer', namespace=ros_namespace(namespace),
                             start_parameter_services=False)
    watch(node, AlarmBoard(), print_changes(out))
    return node


def print_changes(out: Optional[TextIO] = None) -> Callable[[LevelChange], None]:
    """Return a callback printing each LevelChange as one line on ``out`` (default stdout)."""
    def emit(change: LevelChange) -> None:
        print(format_change(change), file=out or sys.stdout, flush=True)
    return emit


def watch(node: Any, board: AlarmBoard,
          on_change: Optional[Callable[[LevelChange], None]] = None) -> Callable[[], bool]:
    """
    Subscribe ``node`` to the ``alarms`` and ``vibration/overall`` topics, feeding ``board``.

    ``on_change(LevelChange)`` is called for every level change and event.
    Returns ``fresh() -> bool``: True once per batch of new data (to redraw).
    A malformed message is counted in ``board.malformed`` and skipped.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rotor_monitor.ros.messages import (
        ALARM_QOS,
        decode_alarms,
        decode_overall,
        MessageFormatError,
        OVERALL_QOS,
        TOPIC_ALARMS,
        TOPIC_OVERALL,
    )
    news = [False]

    def on_alarms(msg):
        try:
            stamp_ns, statuses = decode_alarms(msg, node.resolve_topic_name(TOPIC_ALARMS))
        except MessageFormatError:
            board.malformed += 1
            return
        for change in board.on_alarms(stamp_ns, statuses):
            if on_change is not None:
                on_change(change)
        news[0] = True

    def on_overall(msg):
        try:
            board.on_overall(decode_overall(msg, node.resolve_topic_name(TOPIC_OVERALL)))
        except MessageFormatError:
            board.malformed += 1
            return
        news[0] = True

    node.create_subscription(DiagnosticArray, TOPIC_ALARMS, on_alarms, ALARM_QOS)
    node.create_subscription(DiagnosticArray, TOPIC_OVERALL, on_overall, OVERALL_QOS)

    def fresh() -> bool:
        was, news[0] = news[0], False
        return was
    return fresh
