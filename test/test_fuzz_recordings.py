"""
Property-based fuzzing of recordings: damaged CAN logs and bags never trace back or hang.

Hypothesis mutates small recordings in every format the replay reads
(candump .log, .asc, .blf, .trc, .log.gz, .mcap, .db3): truncation at any
byte and at line / page boundaries, flipped and zeroed bytes, inserted
garbage, binary, NUL and huge lines. The ingest pump over the result must
end (bounded steps) FINISHED or FAILED with one line naming the file; the
replay CLI over mutated real files (test/data) must exit 2 with one line.
The ``ci`` profile (conftest) is derandomized; ``HYPOTHESIS_PROFILE=long``
runs 2000 examples per property.
"""
import gzip
from pathlib import Path
import shutil
import tempfile

from helpers import traffic, write_logs
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rotor_monitor.cli import main as cli_main
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.pump import FAILED, FINISHED, IngestPump
from rotor_monitor.ingest.sources import open_source
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros.bag_writer import BagRecorder
from rotor_monitor.shipped import config_path

pytestmark = pytest.mark.timeout(300)
DATA = Path(__file__).parent / 'data'
# Inserted lines are bounded so an example stays fast; the 50 MB line is in test_recordings_damage.
LINES = st.one_of(st.binary(max_size=300), st.just(bytes(200)),
                  st.integers(1, 1 << 20).map(lambda n: b'7' * n),
                  st.sampled_from([b'(1.0) can0 ZZZ#nothex', b'Begin Triggerblock', b'LOGG',
                                   b'End TriggerBlock', b'(nan) can0 101#00', b'(1e308) x 1#1']))
FUZZ = settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


def make_recordings(root):
    """Write one small recording per format; return (codec, {name: path})."""
    codec, msgs = traffic(40)
    paths = write_logs(root, msgs)
    paths['.log.gz'] = root / 'run.log.gz'
    paths['.log.gz'].write_bytes(gzip.compress(paths['.log'].read_bytes()))
    for storage in ('mcap', 'sqlite3'):
        with BagRecorder(root / storage, storage) as bag:
            for k in range(60):
                bag.write(SpeedSample(10**9 + k * 10**7, ('engine',), np.array([100.0 + k])))
                if k % 4 == 0:
                    bag.write(VibrationBlock(10**9 + k * 10**7, 4096.0, ('de_y',),
                                             np.full((32, 1), k, np.float32)))
        paths[storage] = next((root / storage).glob('*.mcap' if storage == 'mcap' else '*.db3'))
    return codec, paths


ROOT = Path(tempfile.mkdtemp(prefix='fuzz_recordings_'))
CODEC, BASES = make_recordings(ROOT)


def teardown_module():
    """Remove the base recordings."""
    shutil.rmtree(ROOT, ignore_errors=True)


@st.composite
def mutations(draw, data):
    """Return ``data`` (bytes) with one to three mutations hypothesis chose."""
    data = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(['cut', 'cut_at_line', 'cut_at_page', 'flip', 'zero',
                                     'insert_line']))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        lines = [i + 1 for i, b in enumerate(data) if b == 0x0A] or [0]
        if kind == 'cut':
            data = data[:at]
        elif kind == 'cut_at_line':
            data = data[:draw(st.sampled_from(lines))]
        elif kind == 'cut_at_page':
            data = data[:draw(st.integers(0, len(data) // 4096)) * 4096]
        elif kind == 'flip' and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == 'zero':
            size = draw(st.integers(1, 4096))
            data[at:at + size] = bytes(len(data[at:at + size]))
        else:
            where = draw(st.sampled_from(lines))
            data = data[:where] + draw(LINES) + b'\n' + data[where:]
    return bytes(data)


def run_pump(path):
    """Run the ingest pump to its end over ``path``; return (state, error, records)."""
    records = []
    pump = IngestPump(lambda: open_source('auto', str(path), rate=0.0),
                      BlockAssembler(CODEC, block_size=64), records.append, records.append)
    for _ in range(50_000):
        if not pump.step(timeout=0.0, batch=256):
            return pump.state, pump.error, records
    raise AssertionError(f'{path}: the pump did not end')


def check_damaged(name, data, tmp):
    """Write the mutated recording under its format's name and run the pump over it."""
    base = BASES[name]
    path = Path(tmp) / base.name
    path.write_bytes(data)
    state, error, records = run_pump(path)
    assert state in (FINISHED, FAILED)
    if state == FAILED:
        assert str(path) in error and '\n' not in error and len(error) < 2000, error
    else:
        assert records


@pytest.mark.parametrize('name', ['.log', '.asc', '.blf', '.trc', '.log.gz'])
@FUZZ
@given(data=st.data())
def test_a_mutated_can_log_ends_with_records_or_one_line(name, data):
    """Any mutation of a log: the pump ends, FINISHED with records or FAILED with one line."""
    mutated = data.draw(mutations(BASES[name].read_bytes()))
    with tempfile.TemporaryDirectory() as tmp:
        check_damaged(name, mutated, tmp)


@pytest.mark.slow
@pytest.mark.parametrize('name', ['mcap', 'sqlite3'])
@FUZZ
@given(data=st.data())
def test_a_mutated_bag_file_ends_with_records_or_one_line(name, data):
    """Any mutation of a storage file (no metadata.yaml): the pump ends as for a log."""
    mutated = data.draw(mutations(BASES[name].read_bytes()))
    with tempfile.TemporaryDirectory() as tmp:
        check_damaged(name, mutated, tmp)


REAL = sorted(p for p in (DATA / 'canlogs').iterdir()) + \
    sorted(next(p.glob('*.mcap'), None) or next(p.glob('*.db3'))
           for p in (DATA / 'rosbag2').iterdir() if p.name != 'sqlite3_wbag')


@pytest.mark.slow
@FUZZ
@given(data=st.data())
def test_the_replay_cli_over_mutated_real_files_exits_2_with_one_line(data, capsys):
    """Real tools' files, mutated: `rotor-monitor replay` says one line and exits 2."""
    real = data.draw(st.sampled_from(REAL))
    mutated = data.draw(mutations(real.read_bytes()))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / real.name
        path.write_bytes(mutated)
        rc = cli_main(['replay', str(path), '--config', config_path('example_rig.yaml'),
                       '--report', str(Path(tmp) / 'report'), '--no-rerun', '--quiet',
                       '--no-catalog', '--single-process'])
    err = capsys.readouterr().err
    assert rc == 2 and 'Traceback' not in err
    lines = [line for line in err.splitlines() if line.startswith('rotor-monitor replay: error:')]
    assert len(lines) == 1 and str(path) in lines[0], err
