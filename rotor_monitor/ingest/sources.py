"""
Where the ingest gets its data: one source interface, several implementations.

Modelled on python-can's ``BusABC``: ``recv(timeout)`` returns the next item
or None when nothing arrived within ``timeout`` seconds; ``finished`` tells
a replay that has delivered everything; ``shutdown()`` releases it; a source
is a context manager and an iterator. An item is a python-can ``Message``
(to be decoded through the DBC) or, from a bag of our own topics, an
already decoded :class:`~rotor_monitor.records.SpeedSample` /
:class:`~rotor_monitor.records.VibrationBlock`.

* :class:`BusSource` - a live python-can bus from parameters (socketcan on a
  rig, virtual for tests and the demo, vendor interfaces, bitrate / CAN FD).
* :class:`LogSource` - CAN log files through python-can's readers (candump
  ``.log``, Vector ``.asc`` / ``.blf``, PEAK ``.trc``, ``.csv``, ``.mf4``,
  each also gzipped: ``.asc.gz``, ``.blf.gz``, ``.log.gz``, ``.trc.gz``).
* :class:`BagSource` - rosbag2 bags of every version (``.db3`` and
  ``.mcap``, a bag directory or the storage file) holding our
  ``speed``/``vibration`` topics or raw ros2_socketcan frames
  (``can_msgs/msg/Frame``, ``ros2_socketcan_msgs/msg/FdFrame``),
  deserialised with the message definitions stored in the bag, or with the
  ROS 2 default types when the bag stores none. Other topics (service
  events included) are never deserialised, only counted as ignored.

Replays run at the recorded timing (``rate`` 1.0), faster or slower
(``rate`` 2.0, 0.5) or as fast as possible (``rate`` 0). A damaged replay
file delivers everything up to the damage and then raises
:class:`SourceError` naming the file and the offset. What a replay skipped
is counted by kind in ``faults`` (first case of each in ``first_fault``),
and :meth:`Source.report` / :meth:`Source.contents` say what the recording
held, for the replay summary and for the one-line error of a recording
that gives no usable data.
"""
from collections import Counter
import gzip
import logging
import math
from pathlib import Path
import sqlite3
import struct
import time

import can
from can.io.player import MESSAGE_READERS
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rotor_model.errors import RotorModelError
from rotor_monitor.ros.messages import (
    decode_speed,
    decode_vibration,
    MessageFormatError,
    register_msgs,
    TOPIC_TYPES,
    TOPIC_VIBRATION,
)

JOINT_STATE = 'sensor_msgs/msg/JointState'
POINT_CLOUD = 'sensor_msgs/msg/PointCloud2'
# Vibration blocks: the typed message, and the PointCloud2 of older recordings.
VIBRATION_TYPES = (TOPIC_TYPES[TOPIC_VIBRATION], POINT_CLOUD)
CAN_FRAME = 'can_msgs/msg/Frame'
CAN_FD_FRAME = 'ros2_socketcan_msgs/msg/FdFrame'
FRAME_TYPES = (CAN_FRAME, CAN_FD_FRAME)
LOG_SUFFIXES = ('.log', '.asc', '.blf', '.trc', '.csv', '.mf4')
BAG_SUFFIXES = ('.db3', '.mcap')
# ros2_socketcan message definitions (can_msgs from ros_canopen, FdFrame from ros2_socketcan).
FRAME_MSGDEF = ('std_msgs/Header header\nuint32 id\nbool is_rtr\nbool is_extended\n'
                'bool is_error\nuint8 dlc\nuint8[8] data\n')
FD_FRAME_MSGDEF = ('std_msgs/Header header\nuint32 id\nbool is_extended\nbool is_error\n'
                   'uint8 len\nuint8[] data\n')
# Distinct CAN ids / topics listed by name in a report; the rest are summed.
MAX_LISTED = 64


def frame_typestore():
    """Return a ROS 2 Kilted typestore that also knows the ros2_socketcan and our types."""
    typestore = get_typestore(Stores.ROS2_KILTED)
    typestore.register(get_types_from_msg(FRAME_MSGDEF, CAN_FRAME))
    typestore.register(get_types_from_msg(FD_FRAME_MSGDEF, CAN_FD_FRAME))
    return register_msgs(typestore)


def is_service_event(topic, msgtype):
    """Return whether a topic is a ROS 2 service-introspection topic (``*/srv/*_Event``)."""
    return topic.endswith('/_service_event') or ('/srv/' in msgtype and msgtype.endswith('_Event'))


def log_suffix(path):
    """
    Return the CAN log format suffix of ``path`` ('.asc' for ``run.asc.gz``), or '' if none.

    The format is the last suffix, or the one before ``.gz``.
    """
    suffixes = [x.lower() for x in Path(path).suffixes]
    if suffixes and suffixes[-1] == '.gz':
        suffixes = suffixes[:-1]
    return suffixes[-1] if suffixes and suffixes[-1] in LOG_SUFFIXES else ''


class SourceError(RotorModelError):
    """A source that cannot be opened or read on (names the file and the offset)."""


class Source:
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
        self.faults = {}
        self.first_fault = {}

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

    def recv(self, timeout=None):
        """Return the next item, or None if none arrived within ``timeout`` s."""
        raise NotImplementedError

    def shutdown(self):
        """Release the bus or file."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()

    def __iter__(self):
        while not self.finished:
            item = self.recv(timeout=0.1)
            if item is not None:
                yield item


class BusSource(Source):
    """
    A live python-can bus.

    ``interface`` e.g. 'socketcan', 'virtual', 'pcan', 'vector', 'kvaser';
    ``channel`` e.g. 'can0'; ``bitrate`` / ``data_bitrate`` in bit/s (None:
    the interface's setting); ``fd`` for CAN FD; ``options`` further
    keyword arguments of the interface (vendor settings). Bus errors are
    raised as ``can.CanError`` so the caller can reconnect.
    """

    def __init__(self, interface='virtual', channel='rig', bitrate=None, fd=False,
                 data_bitrate=None, **options):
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

    def recv(self, timeout=None):
        """Return the next frame from the bus (None after ``timeout`` s)."""
        msg = self.bus.recv(timeout)
        if msg is not None:
            self.time_ns = int(msg.timestamp * 1e9)
        return msg

    def shutdown(self):
        """Shut the bus down."""
        self.bus.shutdown()


class _Pacer:
    """Hold items back until their recorded time, scaled by ``rate`` (0: no waiting)."""

    def __init__(self, rate):
        if not rate >= 0.0:
            raise SourceError(f'replay rate {rate!r}: must be >= 0 (0 = as fast as possible)')
        self.rate = rate
        self.origin = None

    def wait(self, time_ns, timeout):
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


class _ReplaySource(Source):
    """A source fed by a generator of (time_ns, item), paced by ``rate``."""

    replay = True

    def __init__(self, path, rate):
        super().__init__()
        self.path = Path(path)
        self.name = str(self.path)
        self._pacer = _Pacer(rate)
        self._pending = None
        self._items = None

    def shutdown(self) -> None:
        """Close the recording (also when the replay stops before its end)."""
        if self._items is not None:
            self._items.close()

    def recv(self, timeout=None):
        """Return the next recorded item when its time is due (None if not yet)."""
        if self.finished:
            return None
        if self._pending is None:
            try:
                self._pending = next(self._items)
            except StopIteration:
                self.finished = True
                return None
            except SourceError:
                self.finished = True
                raise
        time_ns, item = self._pending
        if not self._pacer.wait(time_ns, timeout):
            return None
        self._pending = None
        self.time_ns = time_ns
        return item


# python-can readers of binary formats; the others read text.
BINARY_LOGS = ('.blf', '.mf4', '.db')


def _log_reader(path):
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
    if Path(path).suffix.lower() == '.gz':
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


def _truncation(path, reader):
    """Return how an uncompressed log file ends short ('' if it looks complete)."""
    if Path(path).suffix.lower() == '.gz':
        return ''  # gzip itself reports a cut stream (EOFError)
    size = Path(path).stat().st_size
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
        self.kinds = Counter()
        self.ids = Counter()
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


class _SkippedLines(logging.Handler):
    """Count the lines a python-can reader skips with a warning (TRC: 'Failed to parse')."""

    def __init__(self, source):
        super().__init__(logging.WARNING)
        self.source = source

    def emit(self, record):
        self.source._fault('unparsed_line', record.getMessage()[:200])


class LogSource(_ReplaySource):
    """
    Replay a CAN log file with python-can's reader for its suffix (also gzipped).

    ``rate`` 1.0 keeps the recorded timing, 0 replays as fast as possible.
    Frames keep their recorded timestamps; ``tally`` counts them by kind and
    id. A frame without a finite timestamp is skipped (``bad_timestamp``), a
    line the reader skips with a warning is counted (``unparsed_line``). A
    reader that fails mid-file ends the replay with a SourceError naming the
    frame count, the last time and the byte offset.
    """

    def __init__(self, path, rate: float = 1.0) -> None:
        super().__init__(path, rate)
        if not self.path.is_file():
            raise SourceError(f'CAN log {self.path}: no such file')
        self.tally = FrameTally()
        self._count = 0
        self._last = None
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
        self._items = self._frames()

    def _frames(self):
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

    def _damage(self, what):
        """Return the one-line text of a read failure (``what``) after the frames read so far."""
        position = self._position()
        return (f'CAN log {self.path}: damaged after frame {self._count}'
                + (f' (t={self._last:.6f} s)' if self._last is not None else '')
                + (f' at byte offset {position}' if position is not None else '')
                + f': {what}')

    def _position(self):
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


def _frame_message(msg, msgtype, time_ns):
    """Return a ros2_socketcan frame message as a python-can Message."""
    stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    stamp = (stamp_ns or time_ns) * 1e-9
    if msgtype == CAN_FD_FRAME:
        data = bytes(msg.data[:int(msg.len)])
        return can.Message(timestamp=stamp, arbitration_id=int(msg.id),
                           is_extended_id=bool(msg.is_extended), is_fd=True,
                           is_error_frame=bool(msg.is_error), data=data)
    data = bytes(msg.data[:int(msg.dlc)])
    return can.Message(timestamp=stamp, arbitration_id=int(msg.id),
                       is_extended_id=bool(msg.is_extended), is_remote_frame=bool(msg.is_rtr),
                       is_error_frame=bool(msg.is_error), dlc=int(msg.dlc), data=data)


def _deserialize_padded(typestore, raw, msgtype):
    """
    Deserialise CDR that rclpy padded to 8 bytes (bags this project wrote before 2026-12).

    ``rclpy.serialization.serialize_message`` adds up to 7 bytes that DDS
    never sends, which ``Typestore.deserialize_cdr`` rejects beyond 3; more
    than 7 bytes left over is still a SerdeError.
    """
    msgdef = typestore.get_msgdef(msgtype)
    if len(raw) < 4 or raw[0] != 0:
        raise SerdeError(f'{msgtype}: not a CDR message (header {bytes(raw[:4]).hex()})')
    func = msgdef.deserialize_cdr_le if raw[1] & 1 else msgdef.deserialize_cdr_be
    try:
        message, pos = func(raw[4:], 0, msgdef.cls, typestore)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError) as err:
        raise SerdeError(f'{msgtype}: cannot deserialise: {err}') from None
    if pos + 4 + 7 < len(raw):
        raise SerdeError(f'{msgtype}: message is {len(raw)} bytes, its fields end at {pos + 4}')
    return message


def _deserialize(typestore, raw, msgtype):
    """
    Deserialise one CDR message; our own topic types also as the older padded bags hold them.

    Raises SerdeError for bytes that are not a message of ``msgtype``.
    """
    try:
        return typestore.deserialize_cdr(raw, msgtype)
    except (SerdeError, struct.error, UnicodeDecodeError, ValueError, IndexError) as err:
        if msgtype not in (JOINT_STATE, POINT_CLOUD):
            raise SerdeError(f'{msgtype}: cannot deserialise: {err}') from None
    return _deserialize_padded(typestore, raw, msgtype)


def _sqlite_truncation(path):
    """Say where a sqlite file ends if it is shorter than its header's page count."""
    with open(path, 'rb') as stream:
        header = stream.read(100)
    size = Path(path).stat().st_size
    if len(header) < 100 or not header.startswith(b'SQLite format 3'):
        return f' (no sqlite header; file is {size} bytes)'
    page_size = int.from_bytes(header[16:18], 'big') or 65536
    expected = page_size * int.from_bytes(header[28:32], 'big')
    if size < expected:
        return f' (truncated at byte offset {size}; the header says {expected} bytes)'
    return ''


def _types_of(definition, msgtype, encoding):
    """Message types (rosbags fielddefs) of one stored definition, msg or idl."""
    if encoding.lower().startswith('ros2idl') or encoding.lower() == 'idl':
        return get_types_from_idl(definition)
    return get_types_from_msg(definition, msgtype)


def _listing(topics):
    """Return '/a (type, 3 messages), ...' of {topic: {'type', 'messages'}} (MAX_LISTED)."""
    items = [f'{topic} ({info["type"]}, '
             f'{"?" if info["messages"] is None else info["messages"]} messages)'
             for topic, info in sorted(topics.items())]
    more = f' and {len(items) - MAX_LISTED} more' if len(items) > MAX_LISTED else ''
    return ', '.join(items[:MAX_LISTED]) + more


class BagSource(_ReplaySource):
    """
    Replay a rosbag2 bag (directory, ``.db3`` or ``.mcap``, any version) with rosbags.

    Topics used: JointState on ``speed_topic`` -> SpeedSample, VibrationBlock
    (or the legacy PointCloud2) on ``vibration_topic`` -> VibrationBlock (a topic matches by
    full name or by its last name component), every ros2_socketcan frame topic ->
    python-can Message. Only those are deserialised; every other topic
    (service events included) is listed in ``ignored``. Skipped and counted
    in ``faults``: messages that break the topic contract
    (``rejected_message``), bytes that are no message of their type
    (``undecodable_message``), a record stamped like the one before it on
    its topic (``duplicate_message``) or earlier (``time_backwards``). A bag
    with none of the wanted topics raises SourceError listing what it holds
    and what was looked for. A bag whose index or footer is damaged is
    scanned record by record up to the damage.
    """

    def __init__(self, path, rate: float = 1.0, speed_topic: str = 'speed',
                 vibration_topic: str = 'vibration') -> None:
        super().__init__(path, rate)
        if not self.path.exists():
            raise SourceError(f'bag {self.path}: no such file or directory')
        self.speed_topic = speed_topic
        self.vibration_topic = vibration_topic
        self.tally = FrameTally()
        self.ignored = {}
        self.read = {}
        self._last_stamp = {}
        self._count = 0
        self._last_ns = None
        self._items = self._records()

    def _wanted(self, topic, msgtype):
        if is_service_event(topic, msgtype):
            return False
        if msgtype in FRAME_TYPES:
            return True
        for want, kinds in ((self.speed_topic, (JOINT_STATE,)),
                            (self.vibration_topic, VIBRATION_TYPES)):
            if msgtype in kinds and (topic == want or topic.rsplit('/', 1)[-1] == want):
                return True
        return False

    def _looked_for(self):
        return (f'{JOINT_STATE} on {self.speed_topic!r}, {" or ".join(VIBRATION_TYPES)} on '
                f'{self.vibration_topic!r} (full name or last part), or any '
                f'{" / ".join(FRAME_TYPES)} topic')

    def _select(self, topics):
        """
        Split ``topics`` [(topic, msgtype, message count or None)] into wanted and ignored.

        Returns the wanted (topic, msgtype) set; raises SourceError when it is empty.
        """
        wanted = set()
        for topic, msgtype, count in topics:
            if self._wanted(topic, msgtype):
                wanted.add((topic, msgtype))
            else:
                info = self.ignored.setdefault(topic, {'type': msgtype, 'messages': 0})
                info['messages'] = None if count is None or info['messages'] is None \
                    else info['messages'] + count
        if not topics:
            raise SourceError(f'bag {self.path}: holds no topic (an empty bag); the replay '
                              f'reads {self._looked_for()}')
        if not wanted:
            raise SourceError(f'bag {self.path}: holds none of the topics the replay reads: '
                              f'it has {_listing(self.ignored)}; looked for '
                              f'{self._looked_for()} (set --speed-topic / --vibration-topic)')
        return wanted

    def _ignore_message(self, topic, msgtype):
        """Count a message of an unwanted topic met while scanning a damaged bag."""
        info = self.ignored.setdefault(topic, {'type': msgtype, 'messages': 0})
        info['messages'] = (info['messages'] or 0) + 1

    def _typestore(self, topic, msgtype, definition, encoding, default):
        """Return a typestore that knows ``msgtype``: the stored definition, else ROS 2's."""
        if definition:
            store = get_typestore(Stores.EMPTY)
            try:
                store.register(_types_of(definition, msgtype, encoding))
                store.get_msgdef(msgtype)
                return store
            except Exception as err:  # noqa: B902 - rosbags' parsers fail their own ways
                if msgtype not in default.fielddefs:
                    raise SourceError(
                        f'bag {self.path}: topic {topic}: its stored {msgtype} definition '
                        f'cannot be parsed ({type(err).__name__}: {str(err)[:200]})') from None
        if msgtype not in default.fielddefs:
            raise SourceError(f'bag {self.path}: topic {topic}: the bag stores no definition of '
                              f'{msgtype} and it is no ROS 2 default type')
        return default

    def _records(self):
        try:
            reader = Reader(self.path)
            reader.open()
        except Exception as err:  # noqa: B902 - any failure to open: scan record by record
            yield from self._salvage(err)
            return
        messages = None
        try:
            connections = reader.connections
            wanted = self._select([(c.topic, c.msgtype, c.msgcount) for c in connections])
            default = frame_typestore()
            stores = {}
            for c in connections:
                if (c.topic, c.msgtype) in wanted:
                    stored = c.msgdef.format != MessageDefinitionFormat.NONE
                    stores[c.id] = self._typestore(
                        c.topic, c.msgtype, c.msgdef.data if stored else '',
                        'ros2idl' if c.msgdef.format == MessageDefinitionFormat.IDL
                        else 'ros2msg', default)
            used = [c for c in connections if c.id in stores]
            listed = sum(c.msgcount or 0 for c in used)
            messages = reader.messages(connections=used)
            while True:
                try:
                    connection, time_ns, raw = next(messages)
                except StopIteration:
                    if self._count < listed:  # a chunk or page that ends early, silently
                        raise self._damaged(
                            'or cut short', f'the bag lists {listed} messages on the topics '
                            f'read, {self._count} could be read') from None
                    return
                except Exception as err:  # noqa: B902 - storage plugins fail their own ways
                    raise self._damaged('in a message record', err) from None
                item = self._item(connection.topic, connection.msgtype, time_ns, raw,
                                  stores[connection.id])
                if item is not None:
                    yield item
        finally:
            if messages is not None:
                messages.close()  # its cursor first, so the storage closes
            try:
                reader.close()
            except Exception:  # noqa: B902 - closing a damaged bag; nothing was written to it
                pass

    def _damaged(self, where, err):
        last = '' if self._last_ns is None else f', last message at t={self._last_ns * 1e-9:.6f} s'
        what = err if isinstance(err, str) else f'{type(err).__name__}: {str(err)[:200]}'
        return SourceError(f'bag {self.path}: damaged {where} after {self._count} messages'
                           f'{last}: {what}')

    def _item(self, topic, msgtype, time_ns, raw, typestore):
        """Deserialise and convert one wanted message; None (counted) if it is not usable."""
        self._count += 1
        self._last_ns = time_ns
        self.read[topic] = self.read.get(topic, 0) + 1
        where = f'{topic} message {self.read[topic]} (t={time_ns * 1e-9:.6f} s)'
        try:
            msg = _deserialize(typestore, raw, msgtype)
        except SerdeError as err:
            self._fault('undecodable_message', f'{where}: {str(err)[:200]}')
            return None
        try:
            if msgtype in FRAME_TYPES:
                frame = _frame_message(msg, msgtype, time_ns)
                self.tally.add(frame)
                return time_ns, frame
            record = decode_speed(msg, topic) if msgtype == JOINT_STATE \
                else decode_vibration(msg, topic)
        except (MessageFormatError, AttributeError, TypeError, ValueError, OverflowError) as err:
            self._fault('rejected_message', f'{where}: {str(err)[:200]}')
            return None
        previous = self._last_stamp.get(topic)
        if previous is not None and record.stamp_ns <= previous:
            kind = 'duplicate_message' if record.stamp_ns == previous else 'time_backwards'
            self._fault(kind, f'{where}: stamp {record.stamp_ns * 1e-9:.6f} s after '
                              f'{previous * 1e-9:.6f} s')
            return None
        self._last_stamp[topic] = record.stamp_ns
        return time_ns, record

    def report(self) -> dict:
        """Return topics read, ignored, frames and skipped messages (JSON-able)."""
        out = {**super().report(), 'messages_read': dict(self.read),
               'ignored_topics': {t: dict(i) for t, i in self.ignored.items()}}
        if self.tally.total:
            out.update(self.tally.report())
        return out

    def contents(self) -> str:
        """Return what the bag held, in words."""
        read = ', '.join(f'{t} ({n})' for t, n in sorted(self.read.items())) or 'none'
        parts = [f'bag {self.path}: messages read {read}']
        if self.tally.total:
            parts.append(self.tally.text())
        if self.faults:
            parts.append('skipped ' + ', '.join(
                f'{n} {k} (first: {self.first_fault[k]})' for k, n in self.faults.items()))
        if self.ignored:
            parts.append(f'ignored {_listing(self.ignored)}')
        return '; '.join(parts)

    def _storage_files(self, suffix):
        if self.path.is_file():
            return [self.path] if self.path.suffix == suffix else []
        return sorted(self.path.glob(f'*{suffix}'), key=lambda p: (len(p.name), p.name))

    def _salvage(self, open_error):
        mcap_files = self._storage_files('.mcap')
        db3_files = self._storage_files('.db3')
        if not mcap_files and not db3_files:
            raise SourceError(f'bag {self.path}: cannot open ({type(open_error).__name__}: '
                              f'{str(open_error)[:200]}); give a rosbag2 directory or a '
                              f'{" / ".join(BAG_SUFFIXES)} file') from None
        for path in mcap_files:
            yield from self._salvage_mcap(path)
        for path in db3_files:
            yield from self._salvage_db3(path)
        if not self.read and not self.ignored:
            raise SourceError(f'bag {self.path}: holds no message (cannot open it normally: '
                              f'{type(open_error).__name__}: {str(open_error)[:200]})')
        if not self.read:
            raise SourceError(f'bag {self.path}: holds none of the topics the replay reads: '
                              f'it has {_listing(self.ignored)}; looked for '
                              f'{self._looked_for()} (set --speed-topic / --vibration-topic)')

    def _salvage_mcap(self, path):
        """Read an MCAP file record by record (no index needed) up to the damage."""
        default = frame_typestore()
        schemas, channels, ignored = {}, {}, {}
        with open(path, 'rb') as stream:
            records = StreamReader(stream, validate_crcs=True).records
            while True:
                offset = stream.tell()
                try:
                    record = next(records)
                except StopIteration:
                    return
                except Exception as err:  # noqa: B902 - decompressors raise their own types
                    raise SourceError(
                        f'bag {path}: damaged at byte offset {offset} of '
                        f'{path.stat().st_size} after {self._count} messages: '
                        f'{type(err).__name__}: {str(err)[:200] or "the file ends"}') from None
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    schema = schemas.get(record.schema_id)
                    msgtype = schema.name if schema is not None else '?'
                    if schema is not None and self._wanted(record.topic, msgtype):
                        channels[record.id] = (record.topic, msgtype, self._typestore(
                            record.topic, msgtype, schema.data.decode(errors='replace'),
                            schema.encoding, default))
                    else:
                        ignored[record.id] = (record.topic, msgtype)
                        self.ignored.setdefault(record.topic, {'type': msgtype, 'messages': 0})
                elif isinstance(record, Message):
                    if record.channel_id in channels:
                        item = self._item(*channels[record.channel_id][:2], record.log_time,
                                          record.data, channels[record.channel_id][2])
                        if item is not None:
                            yield item
                    elif record.channel_id in ignored:
                        self._ignore_message(*ignored[record.channel_id])

    def _salvage_db3(self, path):
        """Read a sqlite3 bag file row by row (recording order) up to the damage."""
        default = frame_typestore()
        try:
            db = sqlite3.connect(f'file:{path}?immutable=1', uri=True)
        except sqlite3.Error as err:
            raise SourceError(
                f'bag {path}: cannot open: {err}{_sqlite_truncation(path)}') from None
        try:
            topics = {tid: (name, msgtype) for tid, name, msgtype in db.execute(
                'SELECT id, name, type FROM topics')}
            tables = {name for (name,) in db.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
            definitions = {}
            # Bags of ROS 2 releases before Iron have no message_definitions table.
            if 'message_definitions' in tables:
                definitions = {msgtype: (definition, encoding) for msgtype, encoding, definition
                               in db.execute('SELECT topic_type, encoding, encoded_message_'
                                             'definition FROM message_definitions')}
            wanted = {}
            for tid, (topic, msgtype) in topics.items():
                if self._wanted(topic, msgtype):
                    definition, encoding = definitions.get(msgtype, ('', 'ros2msg'))
                    wanted[tid] = (topic, msgtype, self._typestore(
                        topic, msgtype, definition, encoding, default))
                else:
                    self.ignored.setdefault(topic, {'type': msgtype, 'messages': 0})
        except sqlite3.Error as err:
            db.close()
            raise SourceError(f'bag {path}: damaged, cannot read its topics and message '
                              f'definitions: {err}{_sqlite_truncation(path)}') from None
        row = 0
        try:
            rows = db.execute('SELECT id, topic_id, timestamp, data FROM messages ORDER BY id')
            for row, topic_id, time_ns, data in rows:
                if topic_id in wanted:
                    item = self._item(*wanted[topic_id][:2], time_ns, data, wanted[topic_id][2])
                    if item is not None:
                        yield item
                elif topic_id in topics:
                    self._ignore_message(*topics[topic_id])
        except sqlite3.Error as err:
            raise SourceError(f'bag {path}: damaged after message row {row} '
                              f'({self._count} messages read): {err}'
                              f'{_sqlite_truncation(path)}') from None
        finally:
            db.close()


def open_source(kind, path='', rate=1.0, interface='virtual', channel='rig', bitrate=None,
                fd=False, data_bitrate=None, speed_topic='speed', vibration_topic='vibration',
                **options):
    """
    Open a source by kind: 'bus', 'log', 'bag', or 'auto' (from ``path``'s suffix).

    Raises SourceError (or can.CanInitializationError for a bus) with the reason.
    """
    if kind == 'auto':
        kind = 'log' if log_suffix(path) else 'bag' if path else 'bus'
    if kind == 'bus':
        return BusSource(interface, channel, bitrate, fd, data_bitrate, **options)
    if kind == 'log':
        return LogSource(path, rate)
    if kind == 'bag':
        return BagSource(path, rate, speed_topic, vibration_topic)
    raise SourceError(f'source {kind!r}: allowed bus, log, bag, auto')
