"""
The source interface every ingest source implements, and the paced replay base.

See :mod:`rotor_monitor.ingest.sources` for the implementations and
:func:`~rotor_monitor.ingest.sources.open_source`.
"""
from __future__ import annotations

import abc
from collections.abc import Generator, Iterable, Iterator
import os
from pathlib import Path
import time
from types import TracebackType
from typing import Union

import can
from rotor_model.errors import RotorModelError
from rotor_monitor.records import SpeedSample, VibrationBlock

# What a source delivers: a CAN frame (decoded later through the DBC) or, from a bag of
# our own topics, an already decoded record.
SourceItem = Union[can.Message, SpeedSample, VibrationBlock]
# Distinct CAN ids / topics listed by name in a report; the rest are summed.
MAX_LISTED = 64


class SourceError(RotorModelError):
    """A source that cannot be opened or read on (names the file and the offset)."""


class Source(abc.ABC):
    """
    Interface of every source (python-can ``BusABC`` style).

    ``recv(timeout)`` -> item or None; ``finished`` True once a replay has
    delivered its last item; ``time_ns`` the recorded time of the last item
    (ns, for /clock); ``faults`` counts of items skipped by kind (e.g.
    ``rejected_message``, ``duplicate_message``, ``time_backwards``,
    ``undecodable_message``, ``bad_timestamp``) and ``first_fault`` the text
    of the first of each kind; ``replay`` whether it reads a recording (it
    ends) rather than a live bus (it is reopened after an error).
    """

    name = 'source'
    replay = False

    def __init__(self) -> None:
        self.finished = False
        self.time_ns = 0
        self.faults: dict[str, int] = {}
        self.first_fault: dict[str, str] = {}

    def _fault(self, kind: str, text: str) -> None:
        """Count one skipped item of ``kind``; keep the text of the first one."""
        self.faults[kind] = self.faults.get(kind, 0) + 1
        self.first_fault.setdefault(kind, text)

    def report(self) -> dict:
        """Return what the source read and skipped, for the replay summary (JSON-able)."""
        return {'faults': dict(self.faults), 'first_fault': dict(self.first_fault)}

    def contents(self) -> str:
        """Return, in words, what the source delivered (for a recording with no usable data)."""
        return f'{self.name}: ' + (', '.join(f'{n} {k}' for k, n in self.faults.items())
                                   or 'nothing received')

    @abc.abstractmethod
    def recv(self, timeout: float | None = None) -> SourceItem | None:
        """Return the next item, or None if none arrived within ``timeout`` s."""

    def shutdown(self) -> None:
        """Release the bus or file."""

    def __enter__(self) -> Source:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.shutdown()

    def __iter__(self) -> Iterator[SourceItem]:
        while not self.finished:
            item = self.recv(timeout=0.1)
            if item is not None:
                yield item


class _Pacer:
    """Hold items back until their recorded time, scaled by ``rate`` (0: no waiting)."""

    def __init__(self, rate: float) -> None:
        if not rate >= 0.0:
            raise SourceError(f'replay rate {rate!r}: must be >= 0 (0 = as fast as possible)')
        self.rate = rate
        self.origin: tuple[float, int] | None = None

    def wait(self, time_ns: int, timeout: float | None) -> bool:
        """Sleep until ``time_ns`` is due (at most ``timeout`` s); return whether it is due."""
        if self.rate == 0.0:
            return True
        now = time.monotonic()
        if self.origin is None:
            self.origin = (now, time_ns)
        due = self.origin[0] + (time_ns - self.origin[1]) * 1e-9 / self.rate
        delay = due - now
        if delay <= 0.0:
            return True
        if timeout is not None and delay > timeout:
            time.sleep(max(timeout, 0.0))
            return False
        time.sleep(delay)
        return True


class ReplaySource(Source):
    """
    A source that replays a recording: (recorded time ns, item) pairs paced by ``rate``.

    A subclass implements ``_records``, a generator in recording order that
    raises SourceError at the damage; ``rate`` 1.0 keeps the recorded timing,
    2.0 / 0.5 replay faster / slower, 0 as fast as possible.
    """

    replay = True

    def __init__(self, path: str | os.PathLike, rate: float) -> None:
        super().__init__()
        self.path = Path(path)
        self.name = str(self.path)
        self._pacer = _Pacer(rate)
        self._pending: tuple[int, SourceItem] | None = None
        # A generator runs from the first recv, once the subclass has opened its file.
        self._items = self._records()

    @abc.abstractmethod
    def _records(self) -> Generator[tuple[int, SourceItem], None, None]:
        """Yield (recorded time ns, item) in recording order; raise SourceError at damage."""

    def shutdown(self) -> None:
        """Close the recording (also when the replay stops before its end)."""
        self._items.close()

    def recv(self, timeout: float | None = None) -> SourceItem | None:
        """Return the next recorded item when its time is due (None if not yet)."""
        if self.finished:
            return None
        pending = self._pending
        if pending is None:
            try:
                pending = next(self._items)
            except StopIteration:
                self.finished = True
                return None
            except SourceError:
                self.finished = True
                raise
            if self._pacer.rate == 0.0:  # as fast as it reads: nothing to hold back
                self.time_ns = pending[0]
                return pending[1]
            self._pending = pending
        time_ns, item = pending
        if not self._pacer.wait(time_ns, timeout):
            return None
        self._pending = None
        self.time_ns = time_ns
        return item


class MemorySource(Source):
    """
    A replay source over (recording time ns, item) pairs already in memory, as fast as read.

    For records built or read beforehand (benches, tests, an API user's own
    records): the pump sees them as it would see a recording.
    """

    replay = True

    def __init__(self, items: Iterable[tuple[int, SourceItem]],
                 name: str = 'records in memory') -> None:
        super().__init__()
        self.name = name
        self._items = iter(items)

    def recv(self, timeout: float | None = None) -> SourceItem | None:
        """Return the next item (None at the end, which finishes the source)."""
        pair = next(self._items, None)
        if pair is None:
            self.finished = True
            return None
        self.time_ns, item = pair
        return item
