"""
CAN sources: a live python-can bus, and CAN log files through python-can's readers.

* :class:`BusSource` - a live python-can bus from parameters (socketcan on a
  rig, virtual for tests and the demo, vendor interfaces, bitrate / CAN FD).
* :class:`LogSource` - CAN log files (candump ``.log``, Vector ``.asc`` /
  ``.blf``, PEAK ``.trc``, ``.csv``, ``.mf4``, each also gzipped).

:class:`FrameTally` counts the frames a recording held, by kind and by id
(also for the frame topics of a bag).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Generator
import gzip
import logging
import math
import os
from pathlib import Path
import struct
from typing import Any

import can
from can.io.player import MESSAGE_READERS
from rotor_monitor.ingest.source_base import (
    MAX_LISTED,
    ReplaySource,
    Source,
    SourceError,
    SourceItem,
)

LOG_SUFFIXES = ('.log', '.asc', '.blf', '.trc', '.csv', '.mf4')
# python-can readers of binary formats; the others read text.
BINARY_LOGS = ('.blf', '.mf4', '.db')


def log_suffix(path: str | os.PathLike) -> str:
    """
    Return the CAN log format suffix of ``path`` ('.asc' for ``run.asc.gz``), or '' if none.

    The format is the last suffix, or the one before ``.gz``.
    """
    suffixes = [x.lower() for x in Path(path).suffixes]
    if suffixes and suffixes[-1] == '.gz':
        suffixes = suffixes[:-1]
    return suffixes[-1] if suffixes and suffixes[-1] in LOG_SUFFIXES else ''


class BusSource(Source):
    """
    A live python-can bus.

    ``interface`` e.g. 'socketcan', 'virtual', 'pcan', 'vector', 'kvaser';
    ``channel`` e.g. 'can0'; ``bitrate`` / ``data_bitrate`` in bit/s (None:
    the interface's setting); ``fd`` for CAN FD; ``options`` further
    keyword arguments of the interface (vendor settings). Bus errors are
    raised as ``can.CanError`` so the caller can reconnect.
    """

    def __init__(self, interface: str = 'virtual', channel: str = 'rig',
                 bitrate: int | None = None, fd: bool = False, data_bitrate: int | None = None,
                 **options: Any) -> None:
        super().__init__()
        self.name = f'{interface}:{channel}'
        kwargs = dict(options)
        if bitrate:
            kwargs['bitrate'] = int(bitrate)
        if fd:
            kwargs['fd'] = True
            if data_bitrate:
                kwargs['data_bitrate'] = int(data_bitrate)
        try:
            self.bus = can.Bus(interface=interface, channel=channel, **kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as err:
            raise can.CanInitializationError(
                f'CAN bus {self.name}: cannot open ({err})') from err

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Return the next frame from the bus (None after ``timeout`` s)."""
        msg = self.bus.recv(timeout)
        if msg is not None:
            self.time_ns = int(msg.timestamp * 1e9)
        return msg

    def shutdown(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()


def frame_kind(msg: can.Message) -> str:
    """Return the kind a CAN frame is counted as: 'error', 'remote', 'fd' or 'classic'."""
    if msg.is_error_frame:
        return 'error'
    if msg.is_remote_frame:
        return 'remote'
    return 'fd' if msg.is_fd else 'classic'


def frame_id_text(msg: can.Message) -> str:
    """Return a frame's id as candump writes it: 0x101 (11-bit), 0x00000101 (29-bit)."""
    return f'0x{msg.arbitration_id:08X}' if msg.is_extended_id else \
        f'0x{msg.arbitration_id:03X}'


class FrameTally:
    """
    Counts of the CAN frames a recording held: by kind and by id.

    ``kinds`` {'classic'|'fd'|'remote'|'error': count}; ``ids`` the first
    MAX_LISTED distinct ids (``frame_id_text``) with their counts,
    ``other_ids`` frames of further ids.
    """

    def __init__(self) -> None:
        self.kinds: Counter[str] = Counter()
        self.ids: Counter[str] = Counter()
        self.other_ids = 0

    def add(self, msg: can.Message) -> None:
        """Count one frame."""
        kind = frame_kind(msg)
        self.kinds[kind] += 1
        if kind == 'error':
            return
        key = frame_id_text(msg)
        if key in self.ids or len(self.ids) < MAX_LISTED:
            self.ids[key] += 1
        else:
            self.other_ids += 1

    @property
    def total(self) -> int:
        """Return the number of frames counted."""
        return sum(self.kinds.values())

    def report(self) -> dict:
        """Return the counts as a JSON-able dict."""
        return {'frames': self.total, 'kinds': dict(self.kinds), 'ids': dict(self.ids),
                'other_ids_frames': self.other_ids}

    def text(self) -> str:
        """Return the counts in words: '28 frames (20 classic, 8 fd); ids 0x100 (4), ...'."""
        kinds = ', '.join(f'{n} {k}' for k, n in self.kinds.most_common())
        ids = ', '.join(f'{k} ({n})' for k, n in sorted(self.ids.items()))
        more = f' and {self.other_ids} frames of other ids' if self.other_ids else ''
        return f'{self.total} frames ({kinds or "none"}); ids seen: {ids or "none"}{more}'


def _log_reader(path: Path) -> Any:
    """
    Open ``path`` with the python-can reader of its format (gzip-aware).

    Text is decoded with undecodable bytes replaced, so a binary or garbage
    line fails alone (the reader stops there) instead of the whole read
    buffer; ``.asc`` times are kept absolute (its header date plus the
    offsets). The caller checks the suffix (:func:`log_suffix`).
    """
    suffix = log_suffix(path)
    options = {'relative_timestamp': False} if suffix == '.asc' else {}
    binary = suffix in BINARY_LOGS
    stream: Any  # python-can's readers take a file object (annotated as a path)
    if path.suffix.lower() == '.gz':
        stream = gzip.open(path, 'rb') if binary else \
            gzip.open(path, 'rt', encoding='utf-8', errors='replace')
    elif binary:
        stream = open(path, 'rb')
    else:
        stream = open(path, encoding='utf-8', errors='replace')
    try:
        return MESSAGE_READERS[suffix](stream, **options)
    except BaseException:
        stream.close()
        raise


def _truncation(path: Path, reader: Any) -> str:
    """Return how an uncompressed log file ends short ('' if it looks complete)."""
    if path.suffix.lower() == '.gz':
        return ''  # gzip itself reports a cut stream (EOFError)
    size = path.stat().st_size
    expected = getattr(reader, 'file_size', None)  # the BLF header's file size
    if isinstance(reader, can.BLFReader) and expected and size < expected:
        return f'truncated: the BLF header says {expected} bytes, the file has {size}'
    suffix = log_suffix(path)
    if suffix in ('.log', '.asc') and size:
        with open(path, 'rb') as stream:
            stream.seek(max(0, size - 64))
            tail = stream.read()
        # candump ends every line with a newline; Vector tools close an ASC with this line.
        if suffix == '.log' and not tail.endswith(b'\n'):
            return f'truncated: the file ends mid-line at byte offset {size}'
        if suffix == '.asc' and tail.rstrip().rsplit(b'\n', 1)[-1].strip() != b'End TriggerBlock':
            return f"truncated: no 'End TriggerBlock' line at the end (byte offset {size})"
    return ''


class _SkippedLines(logging.Handler):
    """Count the lines a python-can reader skips with a warning (TRC: 'Failed to parse')."""

    def __init__(self, source: Source) -> None:
        super().__init__(logging.WARNING)
        self.source = source

    def emit(self, record: logging.LogRecord) -> None:
        self.source._fault('unparsed_line', record.getMessage()[:200])


class LogSource(ReplaySource):
    """
    Replay a CAN log file with python-can's reader for its suffix (also gzipped).

    ``rate`` 1.0 keeps the recorded timing, 0 replays as fast as possible.
    Frames keep their recorded timestamps; ``tally`` counts them by kind and
    id. A frame without a finite timestamp is skipped (``bad_timestamp``), a
    line the reader skips with a warning is counted (``unparsed_line``). A
    reader that fails mid-file ends the replay with a SourceError naming the
    frame count, the last time and the byte offset.
    """

    def __init__(self, path: str | os.PathLike, rate: float = 1.0) -> None:
        super().__init__(path, rate)
        if not self.path.is_file():
            raise SourceError(f'CAN log {self.path}: no such file')
        self.tally = FrameTally()
        self._count = 0
        self._last: float | None = None
        if log_suffix(self.path) not in MESSAGE_READERS:
            raise SourceError(f'CAN log {self.path}: not a CAN log format; formats: '
                              f'{", ".join(LOG_SUFFIXES)}, each also .gz')
        self._skipped = _SkippedLines(self)
        logging.getLogger('can.io').addHandler(self._skipped)
        try:
            self._reader = _log_reader(self.path)
        except Exception as err:  # noqa: B902 - the readers parse headers their own way
            logging.getLogger('can.io').removeHandler(self._skipped)
            raise SourceError(f'CAN log {self.path}: damaged header, cannot read: '
                              f'{type(err).__name__}: {str(err)[:200]}') from None

    def _records(self) -> Generator[tuple[int, SourceItem], None, None]:
        iterator = iter(self._reader)
        while True:
            try:
                msg = next(iterator)
            except StopIteration:
                truncated = _truncation(self.path, self._reader)
                if truncated:
                    raise SourceError(self._damage(truncated)) from None
                return
            except Exception as err:  # noqa: B902 - every reader fails its own way
                raise SourceError(self._damage(f'{type(err).__name__}: {str(err)[:200]}')) \
                    from None
            stamp = msg.timestamp
            if not isinstance(stamp, (int, float)) or not math.isfinite(stamp) or \
                    abs(stamp) > 1e11:
                self._fault('bad_timestamp', f'frame {self._count + 1}: timestamp {stamp!r}')
                continue
            self._count += 1
            self._last = stamp
            self.tally.add(msg)
            yield int(round(stamp * 1e9)), msg

    def _damage(self, what: str) -> str:
        """Return the one-line text of a read failure (``what``) after the frames read so far."""
        position = self._position()
        return (f'CAN log {self.path}: damaged after frame {self._count}'
                + (f' (t={self._last:.6f} s)' if self._last is not None else '')
                + (f' at byte offset {position}' if position is not None else '')
                + f': {what}')

    def _position(self) -> int | None:
        try:
            return self._reader.file.tell()
        except (AttributeError, OSError, ValueError):
            return None

    def report(self) -> dict:
        """Return the frame counts and the skipped frames (JSON-able)."""
        return {**super().report(), **self.tally.report()}

    def contents(self) -> str:
        """Return what the log held, in words."""
        return f'CAN log {self.path}: {self.tally.text()}'

    def shutdown(self) -> None:
        """Close the log file."""
        super().shutdown()
        logging.getLogger('can.io').removeHandler(self._skipped)
        try:
            self._reader.stop()
        except (OSError, ValueError, struct.error):
            pass  # a damaged file may fail to close; nothing was written to it
