"""Sources: live virtual bus, CAN log files in four formats, rosbag2 bags (mcap, sqlite3)."""
import time

import can
from helpers import assembled, same_records, traffic
import numpy as np
import pytest
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.pump import Backoff, FAILED, IngestPump, RUNNING
from rotor_monitor.ingest.sources import (
    BagSource,
    BusSource,
    LogSource,
    open_source,
    ReplaySource,
    Source,
    SourceError,
)
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros.bag_writer import BagRecorder


@pytest.mark.parametrize('suffix', ['.log', '.asc', '.blf', '.trc'])
def test_log_files_replay_the_recorded_frames(tmp_path, suffix):
    """Each log format gives back the frames, so the ingest makes the same blocks."""
    # python-can writes no CAN FD to .trc: classic accelerometer frames there
    codec, msgs = traffic(1200, 'nde_y') if suffix == '.trc' else traffic()
    path = tmp_path / f'run{suffix}'
    with can.Logger(str(path)) as logger:
        for msg in msgs:
            logger.on_message_received(msg)
    with LogSource(path, rate=0.0) as source:
        replayed = list(source)
    assert len(replayed) == len(msgs)
    assert [m.arbitration_id for m in replayed] == [m.arbitration_id for m in msgs]
    assert all(bytes(a.data) == bytes(b.data) for a, b in zip(replayed, msgs))
    # .asc keeps its start date to the second, .blf to the ms; all keep the intervals
    offset = replayed[0].timestamp - msgs[0].timestamp
    assert abs(offset) < {'.asc': 1.0, '.blf': 1e-3}.get(suffix, 1e-6)
    intervals = np.array([a.timestamp - b.timestamp for a, b in zip(replayed, msgs)]) - offset
    assert np.max(np.abs(intervals)) < 1e-5
    for msg in replayed:
        msg.timestamp -= offset
    same_records(assembled(codec, replayed), assembled(codec, msgs))


def test_log_replay_keeps_the_recorded_timing(tmp_path):
    """At rate 1 a 0.3 s recording takes at least 0.3 s; at rate 0 it does not wait."""
    msgs = [can.Message(timestamp=1000.0 + 0.03 * k, arbitration_id=0x101,
                        is_extended_id=False, data=bytes(8)) for k in range(11)]
    path = tmp_path / 'timed.log'
    with can.Logger(str(path)) as logger:
        for msg in msgs:
            logger.on_message_received(msg)
    start = time.monotonic()
    assert len(list(LogSource(path, rate=1.0))) == 11
    paced = time.monotonic() - start
    start = time.monotonic()
    assert len(list(LogSource(path, rate=0.0))) == 11
    assert paced >= 0.29 and time.monotonic() - start < paced


def test_damaged_log_is_read_up_to_the_damage(tmp_path):
    """A garbage line mid-file: the frames before it, then an error naming file and frame."""
    codec, msgs = traffic(20)
    path = tmp_path / 'bad.log'
    with can.Logger(str(path)) as logger:
        for msg in msgs:
            logger.on_message_received(msg)
    lines = path.read_text().splitlines()
    lines.insert(10, '(1.0) can0 ZZZ#nothex')
    path.write_text('\n'.join(lines) + '\n')
    source = LogSource(path, rate=0.0)
    got = []
    with pytest.raises(SourceError, match=r'bad\.log: damaged after frame 10'):
        for msg in source:
            got.append(msg)
    assert len(got) == 10 and source.finished


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_of_our_topics_replays_the_records(tmp_path, storage):
    """Speed and vibration records written to a bag come back identical."""
    codec, msgs = traffic()
    records = assembled(codec, msgs)
    with BagRecorder(tmp_path / 'topics', storage) as bag:
        for record in records:
            bag.write(record)
    with BagSource(tmp_path / 'topics', rate=0.0) as source:
        replayed = list(source)
    assert any(isinstance(r, SpeedSample) for r in replayed)
    same_records(replayed, records)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_of_raw_can_frames_goes_through_the_dbc(tmp_path, storage):
    """ros2_socketcan frames (classic and FD) in a bag decode like the live bus."""
    codec, msgs = traffic()
    with BagRecorder(tmp_path / 'frames', storage) as bag:
        for msg in msgs:
            bag.write(msg)
    storage_file = next((tmp_path / 'frames').glob('*.mcap' if storage == 'mcap' else '*.db3'))
    with open_source('auto', str(storage_file), rate=0.0) as source:
        replayed = list(source)
    assert len(replayed) == len(msgs)
    assert {m.is_fd for m in replayed} == {True, False}
    same_records(assembled(codec, replayed), assembled(codec, msgs))


def write_long_bag(path, storage):
    """Write 1500 vibration blocks (3 MB, several 1 MiB MCAP chunks); block k holds k."""
    with BagRecorder(path, storage) as bag:
        for k in range(1500):
            bag.write(VibrationBlock(k * 125_000_000, 4096.0, ('de_y',),
                                     np.full((512, 1), k, np.float32)))


def test_truncated_mcap_is_read_up_to_the_damage(tmp_path):
    """An MCAP cut in half: the messages of the whole chunks, then file and byte offset."""
    write_long_bag(tmp_path / 'cut', 'mcap')
    path = next((tmp_path / 'cut').glob('*.mcap'))
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    source = BagSource(tmp_path / 'cut', rate=0.0)
    got = []
    with pytest.raises(SourceError,
                       match=r'cut\.mcap: damaged at byte offset \d+ of \d+ after \d+'):
        for item in source:
            got.append(item)
    assert 0 < len(got) < 1500
    assert [b.samples[0, 0] for b in got] == [float(k) for k in range(len(got))]


def test_corrupted_sqlite_bag_is_read_up_to_the_damage(tmp_path):
    """A db3 with a smashed page in the middle: the rows before it, then file and row."""
    write_long_bag(tmp_path / 'bad', 'sqlite3')
    path = next((tmp_path / 'bad').glob('*.db3'))
    data = bytearray(path.read_bytes())
    middle = len(data) // 2 // 4096 * 4096
    data[middle:middle + 4096] = b'\x5a' * 4096
    path.write_bytes(bytes(data))
    source = BagSource(tmp_path / 'bad', rate=0.0)
    got = []
    with pytest.raises(SourceError, match=r'bad\.db3: damaged after message row \d+'):
        for item in source:
            got.append(item)
    assert 0 < len(got) < 1500


def test_virtual_buses_on_one_channel_share_traffic():
    """Two virtual buses with the same channel name in one process see each other's frames."""
    with BusSource('virtual', 'test_sources_share') as rx, \
            BusSource('virtual', 'test_sources_share', bitrate=500000) as tx:
        tx.bus.send(can.Message(arbitration_id=0x101, is_extended_id=False, data=bytes(8)))
        msg = rx.recv(timeout=1.0)
    assert msg is not None and msg.arbitration_id == 0x101 and not rx.finished


def test_unknown_source_kind_is_rejected():
    """A wrong source kind names the allowed ones."""
    with pytest.raises(SourceError, match='allowed bus, log, bag'):
        open_source('serial')


class FlakyBus(Source):
    """A bus that delivers ``frames`` and fails with a bus error after ``fail_after`` of them."""

    def __init__(self, frames, fail_after):
        super().__init__()
        self.name = 'flaky'
        self.frames = frames
        self.fail_after = fail_after

    def recv(self, timeout=None):
        """Return the next frame, raise once the failure point is reached."""
        if self.fail_after == 0:
            self.fail_after = -1
            raise can.CanOperationError('bus off (controller in bus-off state)')
        if not self.frames:
            return None
        self.fail_after -= 1
        return self.frames.pop(0)


class UnreadableRecording(ReplaySource):
    """A recording whose read fails with an OSError after ``good`` frames (a disk error)."""

    def __init__(self, frames, good):
        self.frames, self.good = frames, good
        super().__init__('cell3.blf', rate=0.0)

    def _records(self):
        for i, frame in enumerate(self.frames):
            if i == self.good:
                raise OSError(5, 'Input/output error')
            yield int(frame.timestamp * 1e9), frame


def test_a_recording_that_fails_to_read_stops_the_replay_and_is_never_reopened():
    """An OSError while reading a recording ends the replay with one line; no reconnect loop."""
    codec, msgs = traffic(40)
    opened = []

    def reopen():
        opened.append(UnreadableRecording(msgs, 30))
        return opened[-1]

    pump = IngestPump(reopen, BlockAssembler(codec, block_size=64), lambda r: None,
                      lambda r: None, backoff=Backoff(first_s=0.0, max_s=0.0))
    steps = 0
    while pump.step(timeout=0.0, batch=8):
        steps += 1
        assert steps < 100, 'the replay kept going after its recording failed'
    assert pump.state == FAILED and len(opened) == 1
    assert pump.error == 'replay stopped: cell3.blf: [Errno 5] Input/output error'
    assert pump.counters.bus_errors == 0 and pump.counters.reconnects == 0


def test_pump_reconnects_with_back_off_and_counts_the_bus_error():
    """A bus-off: the source is closed, reopened after the back-off, and traffic goes on."""
    codec, msgs = traffic(40)
    opened, records = [], []
    buses = [FlakyBus(msgs[:50], 25), FlakyBus(msgs[50:], -1)]

    def reopen():
        opened.append(time.monotonic())
        return buses[len(opened) - 1]

    pump = IngestPump(reopen, BlockAssembler(codec, block_size=64), records.append,
                      records.append, backoff=Backoff(first_s=0.05, max_s=0.1))
    while len(opened) < 2 or buses[1].frames:
        assert pump.step(timeout=0.01)
    counters = pump.counters
    assert (counters.bus_errors, counters.bus_off, counters.reconnects) == (1, 1, 1)
    assert opened[1] - opened[0] >= 0.05 and pump.state == RUNNING
    assert counters.frames == len(msgs) - 25 and records


def test_pump_ends_a_damaged_replay_with_the_error_and_keeps_the_data(tmp_path):
    """A damaged log: blocks up to the damage are published, then FAILED with the reason."""
    codec, msgs = traffic(60)
    path = tmp_path / 'cut.log'
    with can.Logger(str(path)) as logger:
        for msg in msgs:
            logger.on_message_received(msg)
    lines = path.read_text().splitlines()
    path.write_text('\n'.join(lines[:40] + ['garbage'] + lines[40:]) + '\n')
    blocks = []
    pump = IngestPump(lambda: LogSource(path, rate=0.0), BlockAssembler(codec, block_size=64),
                      lambda sample: None, blocks.append)
    while pump.step(timeout=0.01):
        pass
    assert pump.state == FAILED and 'cut.log: damaged after frame 40' in pump.error
    assert sum(b.samples.shape[0] for b in blocks) > 0
