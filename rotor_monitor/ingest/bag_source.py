"""
Bag replay: rosbag2 bags of every version (``.db3`` and ``.mcap``, a directory or the file).

Our ``speed``/``vibration`` topics become records, raw ros2_socketcan frame
topics python-can Messages, deserialised with the message definitions stored
in the bag, or with the ROS 2 default types when the bag stores none. Other
topics (service events included) are never deserialised, only counted as
ignored. A bag whose index or footer is damaged is scanned record by record
up to the damage.
"""
from __future__ import annotations

from collections.abc import Generator
import itertools
import os
from pathlib import Path
import sqlite3
from typing import Any, NamedTuple

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag2 import Reader
from rosbags.serde import SerdeError
from rosbags.typesys.store import Typestore
from rotor_monitor.ingest.bag_types import (
    deserialize,
    frame_message,
    FRAME_TYPES,
    frame_typestore,
    is_service_event,
    JOINT_STATE,
    stored_typestore,
    VIBRATION_TYPES,
)
from rotor_monitor.ingest.can_sources import FrameTally
from rotor_monitor.ingest.fast_cdr import fast_decoder, FastDecoder
from rotor_monitor.ingest.mcap_chunks import (
    channel_connections,
    chunk_messages,
    ChunkError,
    mcap_index,
)
from rotor_monitor.ingest.source_base import MAX_LISTED, ReplaySource, SourceError, SourceItem
from rotor_monitor.ros.encoding import decode_speed, decode_vibration
from rotor_monitor.ros.messages import MessageFormatError, TOPIC_SPEED, TOPIC_VIBRATION

BAG_SUFFIXES = ('.db3', '.mcap')


def _sqlite_truncation(path: Path) -> str:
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


class _Wanted(NamedTuple):
    """A topic the replay reads: its type, the typestore that knows it, its fast decoder."""

    topic: str
    msgtype: str
    typestore: Typestore
    fast: FastDecoder | None


def _listing(topics: dict[str, dict]) -> str:
    """Return '/a (type, 3 messages), ...' of {topic: {'type', 'messages'}} (MAX_LISTED)."""
    items = [f'{topic} ({info["type"]}, '
             f'{"?" if info["messages"] is None else info["messages"]} messages)'
             for topic, info in sorted(topics.items())]
    more = f' and {len(items) - MAX_LISTED} more' if len(items) > MAX_LISTED else ''
    return ', '.join(items[:MAX_LISTED]) + more


class BagSource(ReplaySource):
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

    def __init__(self, path: str | os.PathLike, rate: float = 1.0, speed_topic: str = TOPIC_SPEED,
                 vibration_topic: str = TOPIC_VIBRATION) -> None:
        super().__init__(path, rate)
        if not self.path.exists():
            raise SourceError(f'bag {self.path}: no such file or directory')
        self.speed_topic = speed_topic
        self.vibration_topic = vibration_topic
        self.tally = FrameTally()
        # {topic: {'type': msgtype, 'messages': count or None (not listed)}}
        self.ignored: dict[str, dict[str, Any]] = {}
        self.read: dict[str, int] = {}  # messages read per wanted topic
        self._last_stamp: dict[str, int] = {}
        self._count = 0
        self._last_ns: int | None = None
        self._default_store: Typestore | None = None

    def _wanted(self, topic: str, msgtype: str) -> bool:
        if is_service_event(topic, msgtype):
            return False
        if msgtype in FRAME_TYPES:
            return True
        for want, kinds in ((self.speed_topic, (JOINT_STATE,)),
                            (self.vibration_topic, VIBRATION_TYPES)):
            if msgtype in kinds and (topic == want or topic.rsplit('/', 1)[-1] == want):
                return True
        return False

    def _looked_for(self) -> str:
        return (f'{JOINT_STATE} on {self.speed_topic!r}, {" or ".join(VIBRATION_TYPES)} on '
                f'{self.vibration_topic!r} (full name or last part), or any '
                f'{" / ".join(FRAME_TYPES)} topic')

    def _select(self, topics: list[tuple[str, str, int | None]]) -> set[tuple[str, str]]:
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

    def _ignore_message(self, topic: str, msgtype: str) -> None:
        """Count a message of an unwanted topic met while scanning a damaged bag."""
        info = self.ignored.setdefault(topic, {'type': msgtype, 'messages': 0})
        info['messages'] = (info['messages'] or 0) + 1

    def _channel(self, topic: str, msgtype: str, definition: str, encoding: str) -> _Wanted:
        """Return how to read ``topic``: the typestore of its stored definition, else ROS 2's."""
        store = self._typestore(topic, msgtype, definition, encoding)
        return _Wanted(topic, msgtype, store, fast_decoder(store, msgtype))

    def _default(self) -> Typestore:
        """Return the ROS 2 typestore with the frame types (made once, when first needed)."""
        if self._default_store is None:
            self._default_store = frame_typestore()
        return self._default_store

    def _typestore(self, topic: str, msgtype: str, definition: str, encoding: str) -> Typestore:
        """Return a typestore that knows ``msgtype``: the stored definition, else ROS 2's."""
        if definition:
            try:
                return stored_typestore(definition, msgtype, encoding)
            except Exception as err:  # noqa: B902 - rosbags' parsers fail their own ways
                if msgtype not in self._default().fielddefs:
                    raise SourceError(
                        f'bag {self.path}: topic {topic}: its stored {msgtype} definition '
                        f'cannot be parsed ({type(err).__name__}: {str(err)[:200]})') from None
        if msgtype not in self._default().fielddefs:
            raise SourceError(f'bag {self.path}: topic {topic}: the bag stores no definition of '
                              f'{msgtype} and it is no ROS 2 default type')
        return self._default()

    def _records(self) -> Generator[tuple[int, SourceItem], None, None]:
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
            stores = {}
            for c in connections:
                if (c.topic, c.msgtype) in wanted:
                    stored = c.msgdef.format != MessageDefinitionFormat.NONE
                    stores[c.id] = self._channel(
                        c.topic, c.msgtype, c.msgdef.data if stored else '',
                        'ros2idl' if c.msgdef.format == MessageDefinitionFormat.IDL
                        else 'ros2msg')
            used = [c for c in connections if c.id in stores]
            listed = sum(c.msgcount or 0 for c in used)
            messages = self._messages(reader, used, stores)
            while True:
                try:
                    channel, time_ns, raw = next(messages)
                except StopIteration:
                    if self._count < listed:  # a chunk or page that ends early, silently
                        raise self._damaged(
                            'or cut short', f'the bag lists {listed} messages on the topics '
                            f'read, {self._count} could be read') from None
                    return
                except Exception as err:  # noqa: B902 - storage plugins fail their own ways
                    raise self._damaged('in a message record', err) from None
                item = self._item(channel, time_ns, raw)
                if item is not None:
                    yield item
        finally:
            if messages is not None:
                messages.close()  # rosbags' cursor first, so the storage closes
            try:
                reader.close()
            except Exception:  # noqa: B902 - closing a damaged bag; nothing was written to it
                pass

    def _messages(self, reader: Reader, used: list[Connection],
                  stores: dict[int, _Wanted]) -> Generator[tuple[_Wanted, int, bytes], None, None]:
        """
        Yield (wanted topic, bag time ns, CDR bytes) of the ``used`` connections in bag order.

        An indexed MCAP file straight from its chunks (mcap_chunks) as far as
        that reader vouches for the bytes; rosbags reads the rest (skipping
        what was yielded), and every other bag, and says what is damaged.
        """
        done = 0
        fast = self._chunk_messages(reader, used, stores)
        if fast is not None:
            try:
                for item in fast:
                    yield item
                    done += 1
                return
            except ChunkError:
                pass
            finally:
                fast.close()  # its file
        rest = reader.messages(connections=used)
        try:
            for connection, time_ns, raw in itertools.islice(rest, done, None):
                yield stores[connection.id], time_ns, raw
        finally:
            rest.close()  # its cursor first, so the storage closes

    @staticmethod
    def _chunk_messages(reader: Reader, used: list[Connection], stores: dict[int, _Wanted]
                        ) -> Generator[tuple[_Wanted, int, bytes], None, None] | None:
        """Return the fast reader of a bag of one uncompressed indexed MCAP file, or None."""
        storages = getattr(reader.storage, 'storages', [reader.storage])
        if reader.compression_mode or len(storages) != 1 \
                or Path(storages[0].path).suffix != '.mcap':
            return None
        index = mcap_index(Path(storages[0].path))
        pairs = None if index is None else channel_connections(
            index, used, by_id=storages[0] is reader.storage)
        if index is None or pairs is None:
            return None
        return chunk_messages(index, {cid: stores[c.id] for cid, c in pairs.items()})

    def _damaged(self, where: str, err: Exception | str) -> SourceError:
        last = '' if self._last_ns is None else f', last message at t={self._last_ns * 1e-9:.6f} s'
        what = err if isinstance(err, str) else f'{type(err).__name__}: {str(err)[:200]}'
        return SourceError(f'bag {self.path}: damaged {where} after {self._count} messages'
                           f'{last}: {what}')

    def _item(self, channel: _Wanted, time_ns: int,
              raw: bytes) -> tuple[int, SourceItem] | None:
        """Deserialise and convert one wanted message; None (counted) if it is not usable."""
        self._count += 1
        self._last_ns = time_ns
        topic, msgtype = channel.topic, channel.msgtype
        self.read[topic] = self.read.get(topic, 0) + 1
        try:
            # The direct decoder when it vouches for the bytes; rosbags for the rest.
            record = channel.fast(raw, topic) if channel.fast is not None else None
            if record is None:
                try:
                    msg = deserialize(channel.typestore, raw, msgtype)
                except SerdeError as err:
                    self._fault('undecodable_message', f'{self._where(topic, time_ns)}: '
                                                       f'{str(err)[:200]}')
                    return None
                if msgtype in FRAME_TYPES:
                    frame = frame_message(msg, msgtype, time_ns)
                    self.tally.add(frame)
                    return time_ns, frame
                record = decode_speed(msg, topic) if msgtype == JOINT_STATE \
                    else decode_vibration(msg, topic)
        except (MessageFormatError, AttributeError, TypeError, ValueError, OverflowError) as err:
            self._fault('rejected_message', f'{self._where(topic, time_ns)}: {str(err)[:200]}')
            return None
        previous = self._last_stamp.get(topic)
        if previous is not None and record.stamp_ns <= previous:
            kind = 'duplicate_message' if record.stamp_ns == previous else 'time_backwards'
            self._fault(kind, f'{self._where(topic, time_ns)}: stamp '
                              f'{record.stamp_ns * 1e-9:.6f} s after {previous * 1e-9:.6f} s')
            return None
        self._last_stamp[topic] = record.stamp_ns
        return time_ns, record

    def _where(self, topic: str, time_ns: int) -> str:
        """Name the message of ``topic`` just read, for a fault's text."""
        return f'{topic} message {self.read[topic]} (t={time_ns * 1e-9:.6f} s)'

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

    def _storage_files(self, suffix: str) -> list[Path]:
        if self.path.is_file():
            return [self.path] if self.path.suffix == suffix else []
        return sorted(self.path.glob(f'*{suffix}'), key=lambda p: (len(p.name), p.name))

    def _salvage(self, open_error: Exception) -> Generator[tuple[int, SourceItem], None, None]:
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

    def _salvage_mcap(self, path: Path) -> Generator[tuple[int, SourceItem], None, None]:
        """Read an MCAP file record by record (no index needed) up to the damage."""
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
                        channels[record.id] = self._channel(
                            record.topic, msgtype, schema.data.decode(errors='replace'),
                            schema.encoding)
                    else:
                        ignored[record.id] = (record.topic, msgtype)
                        self.ignored.setdefault(record.topic, {'type': msgtype, 'messages': 0})
                elif isinstance(record, Message):
                    if record.channel_id in channels:
                        item = self._item(channels[record.channel_id], record.log_time,
                                          record.data)
                        if item is not None:
                            yield item
                    elif record.channel_id in ignored:
                        self._ignore_message(*ignored[record.channel_id])

    def _salvage_db3(self, path: Path) -> Generator[tuple[int, SourceItem], None, None]:
        """Read a sqlite3 bag file row by row (recording order) up to the damage."""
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
                    wanted[tid] = self._channel(topic, msgtype, definition, encoding)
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
                    item = self._item(wanted[topic_id], time_ns, data)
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
