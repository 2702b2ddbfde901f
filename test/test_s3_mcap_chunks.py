"""
The chunk reader of indexed MCAP files (ingest/mcap_chunks) against rosbags' MCAP storage.

A bag reads exactly as rosbags reads it (records, their order, faults and
their texts, the error of a damaged bag) whether the chunks overlap in time,
hold their messages out of order or share log times; where the chunk reader
meets bytes it does not vouch for, rosbags reads on and names the damage.
Bags are written with the ``mcap`` library (small chunks, any log-time order).
"""
import random

from mcap.writer import CompressionType, Writer
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rotor_monitor.ingest import bag_source, mcap_chunks
from rotor_monitor.ingest.bag_types import frame_typestore, JOINT_STATE
from rotor_monitor.ingest.sources import BagSource, SourceError
from rotor_monitor.ros.messages import TOPIC_TYPES, TOPIC_VIBRATION

TYPED = TOPIC_TYPES[TOPIC_VIBRATION]
STORE = frame_typestore()
T = STORE.types
T0 = 1_767_225_600 * 10**9


def speed_cdr(stamp_ns, velocity):
    """Return a JointState of one shaft as CDR bytes (rosbags)."""
    sec, nanosec = divmod(stamp_ns, 10**9)
    msg = T[JOINT_STATE](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec, nanosec),
                                        frame_id=''),
        name=['engine'], position=np.array([]), velocity=np.array([velocity]),
        effort=np.array([]))
    return bytes(STORE.serialize_cdr(msg, JOINT_STATE))


def block_cdr(stamp_ns, value):
    """Return a VibrationBlock of one channel and 64 samples as CDR bytes (rosbags)."""
    sec, nanosec = divmod(stamp_ns, 10**9)
    msg = T[TYPED](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec, nanosec),
                                        frame_id='rig'),
        sample_rate_hz=2048.0, channels=['de_y'], units=['m/s^2'], sensor_frames=[''],
        n_samples=64, samples=np.full(64, value, np.float32), sequence=0)
    return bytes(STORE.serialize_cdr(msg, TYPED))


def write_mcap(path, messages, chunk_size=1500, crcs=True):
    """Write (topic, msgtype, log time ns, CDR) messages as a ros2-profile MCAP file."""
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.NONE,
                        enable_crcs=crcs)
        writer.start(profile='ros2', library='test_s3_mcap_chunks')
        channels = {}
        for topic, msgtype, log_ns, raw in messages:
            if topic not in channels:
                text = STORE.generate_msgdef(msgtype, ros_version=2)[0]
                schema = writer.register_schema(msgtype, 'ros2msg', text.encode())
                channels[topic] = writer.register_channel(topic, 'cdr', schema,
                                                          {'offered_qos_profiles': ''})
            writer.add_message(channels[topic], log_ns, raw, log_ns)
        writer.finish()
    return path


def recording(order='in order', n=400, seed=3):
    """Return (topic, msgtype, log time, CDR) of speed samples and blocks, in ``order``."""
    rng = random.Random(seed)
    messages = []
    for i in range(n):
        stamp = T0 + i * 10**7
        log_ns = {'in order': stamp, 'jittered': stamp + rng.randrange(-4, 5) * 10**7,
                  'shared times': T0 + (i // 7) * 10**7,
                  # later chunks of the file start earlier: the second half first in time
                  'halves swapped': stamp + (n // 2 if i < n // 2 else -(n // 2)) * 10**7}[order]
        messages.append(('/speed', JOINT_STATE, log_ns, speed_cdr(stamp, 100.0 + i)))
        if i % 20 == 0:
            messages.append(('/vibration', TYPED, log_ns, block_cdr(stamp, i)))
    return messages


def read(path, monkeypatch, fast):
    """Return (records as comparable tuples, report) or ('error', text) of BagSource."""
    with monkeypatch.context() as patch:
        if not fast:  # rosbags reads every message
            patch.setattr(BagSource, '_chunk_messages', staticmethod(lambda *args: None))
        try:
            with BagSource(path, rate=0.0) as source:
                records = [(type(r).__name__, r.stamp_ns, r.samples.tobytes()
                            if hasattr(r, 'samples') else r.velocity_rad_s.tobytes())
                           for r in source]
                return records, source.report()
        except SourceError as err:
            return 'error', str(err)


def chunk_records_at(path):
    """Return [(chunk index, offset of each message record in the file)] of an MCAP file."""
    index = mcap_chunks.mcap_index(path)
    data = path.read_bytes()
    found = []
    for k, chunk in enumerate(index.chunks):
        pos = chunk.offset + 49  # opcode, length, 3 x u64, crc, '' compression, records length
        end = pos + chunk.uncompressed_size
        while pos < end:
            opcode, size = data[pos], int.from_bytes(data[pos + 1:pos + 9], 'little')
            if opcode == 0x05:
                found.append((k, pos))
            pos += 9 + size
    return found


@pytest.mark.parametrize('order', ['in order', 'jittered', 'shared times', 'halves swapped'])
def test_a_file_reads_in_rosbags_order_by_the_chunk_reader(tmp_path, monkeypatch, order):
    """Overlapping chunks, messages out of order, log times shared across chunks: same reading."""
    path = write_mcap(tmp_path / 'run.mcap', recording(order))
    index = mcap_chunks.mcap_index(path)
    assert len(index.chunks) > 20
    overlaps = sum(a.end_ns >= b.start_ns for a, b in zip(index.chunks, index.chunks[1:]))
    assert (overlaps > 0) == (order != 'in order')
    expected = read(path, monkeypatch, fast=False)
    with monkeypatch.context() as patch:  # rosbags' message reading is never asked
        patch.setattr(Reader, 'messages', None)
        got = read(path, monkeypatch, fast=True)
    assert got == expected
    faults = sum(got[1]['faults'].values())  # stamps out of bag order: time_backwards
    assert len(got[0]) + faults == 420
    assert (faults > 0) == (order in ('jittered', 'halves swapped'))


def test_a_time_sorted_reading_is_what_rosbags_gives_for_every_seed(tmp_path, monkeypatch):
    """Several jittered recordings: rosbags' order, exactly (time_backwards faults included)."""
    for seed in range(4):
        path = write_mcap(tmp_path / f'run{seed}.mcap', recording('jittered', 150, seed),
                          chunk_size=700 + 300 * seed)
        assert read(path, monkeypatch, True) == read(path, monkeypatch, False)


@pytest.mark.parametrize('damage', ['checksum', 'record length', 'message head'])
def test_a_damaged_chunk_is_read_and_reported_by_rosbags(tmp_path, monkeypatch, damage):
    """Bytes the chunk reader does not vouch for: rosbags reads on and names the damage."""
    path = write_mcap(tmp_path / 'run.mcap', recording(), crcs=damage == 'checksum')
    records = chunk_records_at(path)
    chunk, at = next((k, at) for k, at in records if k == 5)
    data = bytearray(path.read_bytes())
    if damage == 'checksum':
        data[at + 40] ^= 0xFF  # a byte of a message's CDR
    elif damage == 'record length':
        data[at + 1:at + 9] = (10**6).to_bytes(8, 'little')
    else:
        data[at + 1:at + 9] = (12).to_bytes(8, 'little')  # shorter than a message head
    path.write_bytes(bytes(data))
    expected = read(path, monkeypatch, fast=False)
    got = read(path, monkeypatch, fast=True)
    assert got == expected
    assert got[0] == 'error' and 'damaged' in got[1], got
    assert chunk > 0  # rosbags read on after the chunk reader had yielded chunks 0..4


def test_files_the_chunk_reader_leaves_to_rosbags(tmp_path):
    """No summary, compressed chunks, a foreign file: mcap_index says None."""
    plain = write_mcap(tmp_path / 'plain.mcap', recording(n=50))
    assert mcap_chunks.mcap_index(plain) is not None
    with open(tmp_path / 'zstd.mcap', 'wb') as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile='ros2')
        schema = writer.register_schema(JOINT_STATE, 'ros2msg', b'')
        channel = writer.register_channel('/speed', 'cdr', schema)
        writer.add_message(channel, T0, speed_cdr(T0, 1.0), T0)
        writer.finish()
    assert mcap_chunks.mcap_index(tmp_path / 'zstd.mcap') is None
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(plain.read_bytes()[:-20])
    assert mcap_chunks.mcap_index(cut) is None
    (tmp_path / 'text.mcap').write_text('not an mcap file at all, but long enough to seek')
    assert mcap_chunks.mcap_index(tmp_path / 'text.mcap') is None


def test_a_rosbag2_directory_pairs_channels_as_rosbags_does(tmp_path, monkeypatch):
    """A rosbag2 directory: its connections matched to the file's channels by topic and QoS."""
    from rotor_monitor.records import SpeedSample
    from rotor_monitor.ros.bag_writer import BagRecorder
    with BagRecorder(tmp_path / 'bag') as bag:
        for i in range(30):
            bag.write(SpeedSample(T0 + i * 10**7, ('engine',), np.array([1.0 + i])))
    with Reader(tmp_path / 'bag') as reader:
        index = mcap_chunks.mcap_index(next((tmp_path / 'bag').glob('*.mcap')))
        pairs = mcap_chunks.channel_connections(index, reader.connections, by_id=False)
        assert [(c.topic, c.msgtype) for c in pairs.values()] == [('/speed', JOINT_STATE)]
        other = [c._replace(ext=c.ext._replace(offered_qos_profiles=[]))
                 for c in reader.connections]
        assert mcap_chunks.channel_connections(index, other, by_id=False) == {}
    with monkeypatch.context() as patch:
        patch.setattr(bag_source.Reader, 'messages', None)
        got = read(tmp_path / 'bag', monkeypatch, True)
    assert got == read(tmp_path / 'bag', monkeypatch, False) and len(got[0]) == 30
