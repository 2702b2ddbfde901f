"""
Damaged recordings: each kind of damage of issue 12 is read up to the damage, then one line.

Every case runs the ingest pump over the damaged file, as a replay does: the
records before the damage come out, then the pump FAILS with one line that
names the file and where it stopped (frame count, time, byte offset or
message row). Nothing raises to the caller.
"""
import gzip
import re
import shutil

from helpers import traffic, write_logs
import numpy as np
import pytest
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.pump import FAILED, FINISHED, IngestPump
from rotor_monitor.ingest.sources import open_source
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros.bag_writer import BagRecorder

N_SPEED = 600
BLOCK_EVERY = 3


def pump_over(path, codec):
    """Run the ingest pump over ``path``; return (state, error, records)."""
    records = []
    pump = IngestPump(lambda: open_source('auto', str(path), rate=0.0),
                      BlockAssembler(codec, block_size=128), records.append, records.append)
    steps = 0
    while pump.step(timeout=0.0):
        steps += 1
        assert steps < 100_000, 'the pump does not end'
    return pump.state, pump.error, records


@pytest.fixture(scope='module')
def logs(tmp_path_factory):
    """Return (codec, frames, {suffix: path}) of one recording in four log formats."""
    root = tmp_path_factory.mktemp('logs')
    codec, msgs = traffic(300)
    return codec, msgs, write_logs(root, msgs)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Return {storage: bag directory} of 600 speed samples and 200 blocks (value = index)."""
    root = tmp_path_factory.mktemp('bags')
    paths = {}
    for storage in ('mcap', 'sqlite3'):
        paths[storage] = root / storage
        with BagRecorder(paths[storage], storage) as bag:
            for k in range(N_SPEED):
                bag.write(SpeedSample(10**9 + k * 10**7, ('engine',), np.array([100.0 + k])))
                if k % BLOCK_EVERY == 0:
                    bag.write(VibrationBlock(10**9 + k * 10**7, 4096.0, ('de_y',),
                                             np.full((64, 1), k, np.float32)))
    return paths


def damaged_copy(src, dst, change):
    """Copy a log file or a bag directory and apply ``change(bytearray) -> bytes`` to its data."""
    if src.is_dir():
        shutil.copytree(src, dst)
        target = next(p for p in dst.iterdir() if p.suffix in ('.mcap', '.db3'))
    else:
        target = dst
        shutil.copy(src, dst)
    target.write_bytes(bytes(change(bytearray(target.read_bytes()))))
    return dst


def insert_line(data, line, after=12):
    """Insert ``line`` after the ``after``-th newline of ``data``."""
    cut = 0
    for _ in range(after):
        cut = data.index(b'\n', cut) + 1
    return data[:cut] + line + b'\n' + data[cut:]


LOG_DAMAGE = {
    'cut mid-line': ('.log', lambda d: d[:len(d) // 2 + 7], 'ends mid-line'),
    'cut to 10 bytes': ('.log', lambda d: d[:10], 'damaged after frame 0'),
    'garbage line': ('.log', lambda d: insert_line(d, b'this is no frame'), 'after frame 12'),
    'binary line': ('.log', lambda d: insert_line(d, bytes(range(256))), 'after frame 12'),
    'NUL line': ('.log', lambda d: insert_line(d, bytes(300)), 'after frame 12'),
    '50 MB line': ('.log', lambda d: insert_line(d, b'7' * (50 << 20)), 'after frame 12'),
    'asc cut': ('.asc', lambda d: d[:len(d) // 2], 'End TriggerBlock'),
    'blf cut': ('.blf', lambda d: d[:len(d) // 2], 'the BLF header says'),
    'blf flipped header': ('.blf', lambda d: d[:4] + bytes([d[4] ^ 0xFF]) + d[5:], 'damaged'),
    'blf zeroed header': ('.blf', lambda d: d[:4] + bytes(64) + d[68:], 'damaged header'),
    'blf flipped data': ('.blf', lambda d: d[:200] + bytes([d[200] ^ 0x55]) + d[201:],
                         'decompressing'),
    'blf zeroed data': ('.blf', lambda d: d[:-10] + bytes(10), 'damaged after frame'),
}


@pytest.mark.parametrize('case', sorted(LOG_DAMAGE))
def test_a_damaged_log_is_read_up_to_the_damage(logs, tmp_path, case):
    """Frames before the damage give records; then FAILED with one line naming file and place."""
    codec, msgs, paths = logs
    suffix, change, where = LOG_DAMAGE[case]
    path = damaged_copy(paths[suffix], tmp_path / f'damaged{suffix}', change)
    state, error, records = pump_over(path, codec)
    assert state == FAILED
    assert error.startswith(f'CAN log {path}') and '\n' not in error and where in error, error
    assert len(error) < 600
    if where == 'after frame 12':
        assert 'damaged after frame 12 ' in error and 't=' in error


def test_a_garbage_line_in_a_trc_is_skipped_and_counted(logs, tmp_path):
    """The PCAN reader skips a line it cannot parse: counted, its text kept, the rest read."""
    codec, msgs, paths = logs
    path = damaged_copy(paths['.trc'], tmp_path / 'bad.trc',
                        lambda d: insert_line(d, b'\x00\xff garbage', after=40))
    with open_source('auto', str(path), rate=0.0) as source:
        frames = list(source)
    assert len(frames) == len([m for m in msgs if not m.is_fd])
    assert source.faults == {'unparsed_line': 1}
    assert 'Failed to parse' in source.first_fault['unparsed_line']


def test_a_gzipped_log_cut_short_is_read_up_to_the_damage(logs, tmp_path):
    """A .log.gz cut in half: the frames gzip gives back, then the end of stream is reported."""
    codec, msgs, paths = logs
    packed = gzip.compress(paths['.log'].read_bytes())
    path = tmp_path / 'run.log.gz'
    path.write_bytes(packed[:len(packed) // 2])
    state, error, records = pump_over(path, codec)
    assert state == FAILED and 'run.log.gz: damaged after frame' in error
    assert 'EOFError' in error and records


BAG_DAMAGE = {
    'mcap cut to 8 bytes': ('mcap', lambda d: d[:8], r'damaged at byte offset \d+ of 8 '),
    'mcap without its last 200 bytes': ('mcap', lambda d: d[:-200], 'damaged at byte offset'),
    'mcap without its last byte': ('mcap', lambda d: d[:-1], 'damaged at byte offset'),
    'db3 cut in half': ('sqlite3', lambda d: d[:len(d) // 2], 'truncated at byte offset'),
    'db3 flipped bits': ('sqlite3', lambda d: bytes(b ^ 0x04 if i % 997 == 0 else b
                                                    for i, b in enumerate(d)), 'damaged'),
    # A page of the messages table (a zeroed index or free page loses nothing).
    'db3 zeroed page': ('sqlite3', lambda d: d[:10 * 4096] + bytes(4096) + d[11 * 4096:],
                        r'damaged after message row \d+'),
}


@pytest.mark.parametrize('case', sorted(BAG_DAMAGE))
def test_a_damaged_bag_is_read_up_to_the_damage(bags, tmp_path, case):
    """Records in recording order up to the damage (values = their index); then one line."""
    storage, change, where = BAG_DAMAGE[case]
    codec, _ = traffic(1)
    path = damaged_copy(bags[storage], tmp_path / 'bag', change)
    state, error, records = pump_over(path, codec)
    assert state == FAILED and str(path) in error and '\n' not in error, error
    assert re.search(where, error), error
    speeds = [float(r.velocity_rad_s[0]) - 100.0 for r in records if isinstance(r, SpeedSample)]
    blocks = [float(r.samples[0, 0]) for r in records if isinstance(r, VibrationBlock)]
    assert speeds == list(range(len(speeds))) and len(speeds) <= N_SPEED
    assert blocks == list(range(0, BLOCK_EVERY * len(blocks), BLOCK_EVERY))


def test_an_undamaged_bag_and_log_finish(bags, logs):
    """The same pump over the intact files: every record, FINISHED (the checks above are real)."""
    codec, msgs, paths = logs
    for path in list(paths.values()):
        state, error, records = pump_over(path, codec)
        assert state == FINISHED and records, (path, error)
    for path in bags.values():
        state, error, records = pump_over(path, codec)
        assert (state, len(records)) == (FINISHED, N_SPEED + N_SPEED // BLOCK_EVERY)


@pytest.mark.slow
def test_the_replay_report_says_where_a_damaged_log_stopped(logs, tmp_path, capsys):
    """Through the CLI: a report of the frames before the damage, and the damage in 'missing'."""
    import json

    from rotor_monitor.cli import main as cli_main
    from rotor_monitor.shipped import config_path
    codec, msgs, paths = logs
    path = damaged_copy(paths['.log'], tmp_path / 'cut.log', lambda d: d[:len(d) * 3 // 4 + 5])
    rc = cli_main(['replay', str(path), '--config', config_path('example_rig.yaml'),
                   '--report', str(tmp_path / 'report'), '--no-rerun', '--quiet',
                   '--no-catalog', '--single-process', '--vibration-channel', 'de_y=ACCEL_FD:0',
                   '--vibration-channel', 'nde_y=ACCEL:0', '--speed-channel', 'engine=TACH_1'])
    out = capsys.readouterr().out
    assert rc == 0
    summary = json.loads((tmp_path / 'report' / 'summary.json').read_text())
    assert 'cut.log: damaged after frame' in summary['coverage']['damaged']
    assert 'ends mid-line' in summary['coverage']['damaged']
    assert any('ends in damage' in line and 'cut.log' in line for line in summary['missing'])
    assert 'missing: The bag ends in damage' in out or 'ends in damage' in out
