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
* :class:`LogSource` - CAN log files through ``can.LogReader`` (candump
  ``.log``, ``.asc``, ``.blf``, ``.trc``, ...).
* :class:`BagSource` - rosbag2 bags (``.db3`` and ``.mcap``, a bag directory
  or the storage file) holding our ``speed``/``vibration`` topics or raw
  ros2_socketcan frames (``can_msgs/msg/Frame``,
  ``ros2_socketcan_msgs/msg/FdFrame``), deserialised with the message
  definitions stored in the bag.

Replays run at the recorded timing (``rate`` 1.0), faster or slower
(``rate`` 2.0, 0.5) or as fast as possible (``rate`` 0). A damaged replay
file delivers everything up to the damage and then raises
:class:`SourceError` naming the file and the offset.
"""
from pathlib import Path
import sqlite3
import struct
import time

import can
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rotor_model.errors import RotorModelError

from rotor_monitor.messages import decode_speed, decode_vibration, MessageFormatError

JOINT_STATE = 'sensor_msgs/msg/JointState'
POINT_CLOUD = 'sensor_msgs/msg/PointCloud2'
CAN_FRAME = 'can_msgs/msg/Frame'
CAN_FD_FRAME = 'ros2_socketcan_msgs/msg/FdFrame'
FRAME_TYPES = (CAN_FRAME, CAN_FD_FRAME)
LOG_SUFFIXES = ('.log', '.asc', '.blf', '.trc', '.csv', '.mf4')
BAG_SUFFIXES = ('.db3', '.mcap')


class SourceError(RotorModelError):
    """A source that cannot be opened or read on (names the file and the offset)."""


class Source:
    """
    Interface of every source (python-can ``BusABC`` style).

    ``recv(timeout)`` -> item or None; ``finished`` True once a replay has
    delivered its last item; ``time_ns`` the recorded time of the last item
    (ns, for /clock); ``faults`` counts of items skipped by kind.
    """

    name = 'source'

    def __init__(self):
        self.finished = False
        self.time_ns = 0
        self.faults = {}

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

    def __init__(self, path, rate):
        super().__init__()
        self.path = Path(path)
        self.name = str(self.path)
        self._pacer = _Pacer(rate)
        self._pending = None
        self._items = None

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


class LogSource(_ReplaySource):
    """
    Replay a CAN log file with ``can.LogReader`` (format from the suffix).

    ``rate`` 1.0 keeps the recorded timing, 0 replays as fast as possible.
    Frames keep their recorded timestamps.
    """

    def __init__(self, path, rate=1.0):
        super().__init__(path, rate)
        if not self.path.is_file():
            raise SourceError(f'CAN log {self.path}: no such file')
        try:
            # .asc stores times relative to its header date; keep them absolute
            options = {'relative_timestamp': False} if self.path.suffix.lower() == '.asc' else {}
            self._reader = can.LogReader(str(self.path), **options)
        except (ValueError, OSError) as err:
            raise SourceError(f'CAN log {self.path}: cannot read ({err}); '
                              f'formats: {", ".join(LOG_SUFFIXES)}') from None
        self._items = self._frames()

    def _frames(self):
        count = 0
        last = None
        iterator = iter(self._reader)
        while True:
            try:
                msg = next(iterator)
            except StopIteration:
                return
            except Exception as err:  # noqa: B902 - every reader fails its own way
                position = self._position()
                raise SourceError(
                    f'CAN log {self.path}: damaged after frame {count}'
                    + (f' (t={last:.6f} s)' if last is not None else '')
                    + (f' at byte offset {position}' if position is not None else '')
                    + f': {type(err).__name__}: {err}') from None
            count += 1
            last = msg.timestamp
            yield int(round(msg.timestamp * 1e9)), msg

    def _position(self):
        try:
            return self._reader.file.tell()
        except (AttributeError, OSError, ValueError):
            return None

    def shutdown(self):
        """Close the log file."""
        self._reader.stop()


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


def _deserialize(typestore, raw, msgtype):
    """
    Deserialise little/big-endian CDR, allowing the final alignment padding.

    rclpy (Fast CDR) pads a message to 8 bytes, which
    ``Typestore.deserialize_cdr`` rejects beyond 3 bytes; more than 7 bytes
    left over is still a SerdeError.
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


class BagSource(_ReplaySource):
    """
    Replay a rosbag2 bag (directory, ``.db3`` or ``.mcap``) with rosbags.

    Topics used: JointState on ``speed_topic`` -> SpeedSample, PointCloud2
    on ``vibration_topic`` -> VibrationBlock (a topic matches by full name
    or by its last name component), every ros2_socketcan frame topic ->
    python-can Message. Messages that break the topic contract are counted
    in ``faults['bad_message']`` and skipped. A bag whose index or footer is
    damaged is scanned record by record up to the damage.
    """

    def __init__(self, path, rate=1.0, speed_topic='speed', vibration_topic='vibration'):
        super().__init__(path, rate)
        if not self.path.exists():
            raise SourceError(f'bag {self.path}: no such file or directory')
        self.speed_topic = speed_topic
        self.vibration_topic = vibration_topic
        self._count = 0
        self._last_ns = None
        self._items = self._records()

    def _wanted(self, topic, msgtype):
        if msgtype in FRAME_TYPES:
            return True
        for want, kind in ((self.speed_topic, JOINT_STATE), (self.vibration_topic, POINT_CLOUD)):
            if msgtype == kind and (topic == want or topic.rsplit('/', 1)[-1] == want):
                return True
        return False

    def _convert(self, topic, msgtype, time_ns, msg):
        if msgtype in FRAME_TYPES:
            return _frame_message(msg, msgtype, time_ns)
        if msgtype == JOINT_STATE:
            return decode_speed(msg, topic)
        return decode_vibration(msg, topic)

    def _damaged(self, where, err):
        last = '' if self._last_ns is None else f', last message at t={self._last_ns * 1e-9:.6f} s'
        return SourceError(f'bag {self.path}: damaged {where} after {self._count} messages'
                           f'{last}: {err}')

    def _records(self):
        try:
            reader = AnyReader([self.path])
            reader.open()
        except (AnyReaderError, FileNotFoundError, OSError) as err:
            yield from self._salvage(err)
            return
        try:
            connections = [c for c in reader.connections if self._wanted(c.topic, c.msgtype)]
            messages = reader.messages(connections=connections)
            while True:
                try:
                    connection, time_ns, raw = next(messages)
                    msg = _deserialize(reader.typestore, raw, connection.msgtype)
                except StopIteration:
                    return
                except (AnyReaderError, SerdeError, ValueError, EOFError, OSError) as err:
                    raise self._damaged('in a message record', err) from None
                item = self._item(connection.topic, connection.msgtype, time_ns, msg)
                if item is not None:
                    yield item
        finally:
            reader.close()

    def _item(self, topic, msgtype, time_ns, msg):
        self._count += 1
        self._last_ns = time_ns
        try:
            return time_ns, self._convert(topic, msgtype, time_ns, msg)
        except MessageFormatError:
            self.faults['bad_message'] = self.faults.get('bad_message', 0) + 1
            return None

    def _storage_file(self, suffix):
        if self.path.is_file():
            return self.path if self.path.suffix == suffix else None
        files = sorted(self.path.glob(f'*{suffix}'))
        return files[0] if files else None

    def _salvage(self, open_error):
        mcap_file = self._storage_file('.mcap')
        db3_file = self._storage_file('.db3')
        if mcap_file is not None:
            yield from self._salvage_mcap(mcap_file)
        elif db3_file is not None:
            yield from self._salvage_db3(db3_file)
        else:
            raise SourceError(f'bag {self.path}: cannot open ({open_error}); give a rosbag2 '
                              f'directory or a {" / ".join(BAG_SUFFIXES)} file') from None

    def _salvage_mcap(self, path):
        """Read an MCAP file record by record (no index needed) up to the damage."""
        typestore = get_typestore(Stores.EMPTY)
        schemas, channels = {}, {}
        with open(path, 'rb') as stream:
            records = StreamReader(stream, validate_crcs=True).records
            while True:
                offset = stream.tell()
                try:
                    record = next(records)
                except StopIteration:
                    return
                except (McapError, ValueError, EOFError, OSError) as err:
                    raise SourceError(
                        f'bag {path}: damaged at byte offset {offset} after {self._count} '
                        f'messages: {type(err).__name__}: {err}') from None
                if isinstance(record, Schema):
                    schemas[record.id] = record
                    if record.name not in typestore.fielddefs and record.data:
                        typestore.register(_types_of(record.data.decode(), record.name,
                                                     record.encoding))
                elif isinstance(record, Channel):
                    schema = schemas.get(record.schema_id)
                    if schema is not None and self._wanted(record.topic, schema.name):
                        channels[record.id] = (record.topic, schema.name)
                elif isinstance(record, Message) and record.channel_id in channels:
                    topic, msgtype = channels[record.channel_id]
                    try:
                        msg = _deserialize(typestore, record.data, msgtype)
                    except (SerdeError, ValueError, KeyError) as err:
                        raise SourceError(
                            f'bag {path}: damaged message near byte offset {offset} after '
                            f'{self._count} messages: {err}') from None
                    item = self._item(topic, msgtype, record.log_time, msg)
                    if item is not None:
                        yield item

    def _salvage_db3(self, path):
        """Read a sqlite3 bag row by row (recording order) up to the damage."""
        typestore = get_typestore(Stores.EMPTY)
        try:
            db = sqlite3.connect(f'file:{path}?immutable=1', uri=True)
            topics = {tid: (name, msgtype) for tid, name, msgtype in db.execute(
                'SELECT id, name, type FROM topics')}
            for msgtype, encoding, definition in db.execute(
                    'SELECT topic_type, encoding, encoded_message_definition '
                    'FROM message_definitions'):
                if definition and msgtype not in typestore.fielddefs:
                    typestore.register(_types_of(definition, msgtype, encoding))
        except sqlite3.Error as err:
            raise SourceError(f'bag {path}: damaged, cannot read its topics and message '
                              f'definitions: {err}{_sqlite_truncation(path)}') from None
        wanted = {tid: t for tid, t in topics.items() if self._wanted(*t)}
        row = 0
        try:
            rows = db.execute('SELECT id, topic_id, timestamp, data FROM messages ORDER BY id')
            for row, topic_id, time_ns, data in rows:
                if topic_id in wanted:
                    topic, msgtype = wanted[topic_id]
                    msg = _deserialize(typestore, data, msgtype)
                    item = self._item(topic, msgtype, time_ns, msg)
                    if item is not None:
                        yield item
        except (sqlite3.Error, SerdeError, ValueError, KeyError) as err:
            raise SourceError(f'bag {path}: damaged after message row {row} '
                              f'({self._count} messages read): {err}') from None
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
        suffix = Path(path).suffix.lower()
        kind = 'log' if suffix in LOG_SUFFIXES else 'bag' if path else 'bus'
    if kind == 'bus':
        return BusSource(interface, channel, bitrate, fd, data_bitrate, **options)
    if kind == 'log':
        return LogSource(path, rate)
    if kind == 'bag':
        return BagSource(path, rate, speed_topic, vibration_topic)
    raise SourceError(f'source {kind!r}: allowed bus, log, bag, auto')
