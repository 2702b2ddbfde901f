"""
The replay's .rrd written by a forked process (rotor_monitor.offline.dashboard_process).

The replay's main process must not load Rerun, and the forked writer's
.rrd must hold what a view in the main process writes: every entity, every
row, every value (only the wall-clock start time of the recording differs).
The replays run in a fresh interpreter: this test process has Rerun loaded
(helpers), and a replay here logs in this process.
"""
import json
import os
import subprocess
import sys

from helpers import read_rrd, records, write_bag
from helpers import REPLAY_CONFIG as CONFIG
from helpers import REPLAY_FS as FS
import numpy as np
import pyarrow as pa
import pytest
from rotor_model.errors import RotorModelError
from rotor_monitor.analysis.comparator import ComparatorOutput
from rotor_monitor.analysis.dsp import SpectrumFrame
import rotor_monitor.offline.alarm_replay as alarm_replay
from rotor_monitor.records import VibrationBlock
from rotor_monitor.sim.simulator import RigSimulator
from rotor_monitor.views.dashboard_feed import DecimatedSignal, shown, signal_decimation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# In a fresh interpreter: the forked replay, whether Rerun got loaded, a bad rerun_path
# (refused before the replay starts), then the replay logging in its own process (which
# loads Rerun).
SCRIPT = r"""
import json, sys
from rotor_model.errors import RotorModelError
from rotor_monitor.offline.replay import replay, ReplaySettings
bag, config, forked, local, bad = sys.argv[1:]
replay(bag, config, ReplaySettings(progress=False, rerun_path=forked))
loaded = 'rerun' in sys.modules
try:
    replay(bag, config, ReplaySettings(progress=False, rerun_path=bad))
    error = ''
except RotorModelError as err:
    error = str(err)
replay(bag, config, ReplaySettings(progress=False, parallel=False, rerun_path=local))
print(json.dumps({'rerun_loaded': loaded, 'error': error}))
"""


def _ints(column):
    """Return a column of time stamps as int64 ns (pyarrow cannot make datetimes of ns)."""
    return column.cast(pa.int64()) if pa.types.is_timestamp(column.type) else column


def _content(path):
    """Return {entity: sorted rows}, a row the JSON of its cells but log time and row id."""
    out = {}
    for entity, batches in read_rrd(str(path)).items():
        rows = []
        for batch in batches:
            names = [n for n in batch.schema.names if 'log_time' not in n and 'RowId' not in n]
            columns = {n: _ints(batch.column(n)).to_pylist() for n in names}
            rows += [json.dumps({n: columns[n][i] for n in names if columns[n][i] is not None},
                                sort_keys=True, default=str) for i in range(batch.num_rows)]
        out[str(entity)] = sorted(rows)
    return out


@pytest.mark.slow
def test_forked_rrd_holds_what_the_main_process_writes_and_rerun_stays_out(tmp_path):
    """The replay's main process never imports rerun; its forked .rrd is the one-process one."""
    simulator = RigSimulator(CONFIG, truth_perturb=0.05, sample_rate_hz=FS, seed=5)
    bag = write_bag(tmp_path / 'bag', records(simulator.synthesize('runup:500:3300:12s')))
    forked, local = tmp_path / 'forked' / 'replay.rrd', tmp_path / 'local' / 'replay.rrd'
    bad = tmp_path / 'folder'
    bad.mkdir()
    done = subprocess.run([sys.executable, '-c', SCRIPT, str(bag), CONFIG, str(forked),
                           str(local), str(bad)], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report['rerun_loaded'] is False
    assert report['error'].startswith(f'rerun_path {bad}: the .rrd cannot be written (it is '
                                      'a folder)'), report['error']
    want, got = _content(local), _content(forked)
    assert len(want) > 20 and {'/speed/xhd', '/signal/pb_y', '/spectrum/pb_y',
                               '/waterfall/time/pb_y', '/campbell/operating_point'} <= set(want)
    assert set(got) == set(want)
    for entity in want:
        if entity != '/__properties':  # the recording's wall-clock start time
            assert got[entity] == want[entity], entity


class _Recorder:
    """A dashboard view that keeps what it is given."""

    def __init__(self):
        self.records = []
        self.dropped = 0

    def log_now(self, record):
        self.records.append(record)

    def close(self, timeout_s=10.0):
        pass


@pytest.mark.parametrize('fs, lengths', [(10_000.0, [1234, 777, 20, 3, 4001]),
                                         (2048.0, [1024, 1024, 1025, 1023]),
                                         (300.0, [17, 5])])
def test_blocks_decimated_as_they_come_equal_the_joined_blocks_decimated(monkeypatch, tmp_path,
                                                                         fs, lengths):
    """Contiguous blocks of any lengths: the samples and times the view keeps of them joined."""
    recorder = _Recorder()
    monkeypatch.setattr(alarm_replay, 'open_dashboard', lambda *args: recorder)
    dashboard = alarm_replay._Dashboard(str(tmp_path / 'replay.rrd'), None)
    rng = np.random.default_rng(1)
    stamp, blocks = 10**18, []
    for n in lengths:
        samples = rng.standard_normal((n, 2)).astype(np.float32)
        block = VibrationBlock(stamp, fs, ('a', 'b'), samples)
        blocks.append(block)
        dashboard.add(block, ComparatorOutput())
        stamp += block.duration_ns
    dashboard.close()
    [signal] = recorder.records
    assert isinstance(signal, DecimatedSignal)
    # What RerunView logged of the joined blocks before: every step-th sample, from the first.
    step = max(1, int(fs // 500.0))
    joined = np.concatenate([b.samples for b in blocks])
    np.testing.assert_array_equal(signal.samples, joined[::step])
    assert (signal.stamp_ns, signal.period_ns) == (blocks[0].stamp_ns, int(step * 1e9 / fs))
    assert signal_decimation(fs, 500.0) == (step, signal.period_ns)


def test_blocks_not_contiguous_are_separate_signals(monkeypatch, tmp_path):
    """A gap between blocks ends a signal: the next starts at its own block's stamp."""
    recorder = _Recorder()
    monkeypatch.setattr(alarm_replay, 'open_dashboard', lambda *args: recorder)
    dashboard = alarm_replay._Dashboard(str(tmp_path / 'replay.rrd'), None)
    first = VibrationBlock(0, 10_000.0, ('a',), np.arange(30, dtype=np.float32)[:, None])
    second = VibrationBlock(first.duration_ns + 10**6, 10_000.0, ('a',),
                            np.arange(30, 60, dtype=np.float32)[:, None])
    dashboard.add(first, ComparatorOutput())
    dashboard.add(second, ComparatorOutput())
    dashboard.close()
    assert [s.stamp_ns for s in recorder.records] == [0, second.stamp_ns]
    assert [s.samples[:, 0].tolist() for s in recorder.records] == [[0, 20], [30, 50]]


def test_dashboard_process_that_failed_says_so(tmp_path, monkeypatch):
    """A child that cannot write the .rrd: close() raises one line naming rerun_path."""
    from rotor_monitor.offline import dashboard_process
    monkeypatch.setattr(dashboard_process, '_local_view', _failing_view)
    process = dashboard_process.DashboardProcess(str(tmp_path), None, {})
    for _ in range(3 * dashboard_process.BATCH_RECORDS):  # sends into a pipe nobody reads
        process.log_now(ComparatorOutput())
    with pytest.raises(RotorModelError, match=r'^replay dashboard process failed: rerun_path '):
        process.close(timeout_s=30.0)


# In a fresh interpreter: a replay whose dashboard process dies (os._exit) mid-run.
DYING = r"""
import json, os, sys
from rotor_monitor.offline import dashboard_process
from rotor_monitor.offline.replay import replay, ReplaySettings
real = dashboard_process._local_view


class Dying:
    def __init__(self, view):
        self.view, self.logged = view, 0

    def log_now(self, record):
        self.logged += 1
        if self.logged == 10:
            os._exit(3)  # as the OOM killer would end it
        self.view.log_now(record)


dashboard_process._local_view = lambda *args: Dying(real(*args))
bag, config, rrd = sys.argv[1:]
result = replay(bag, config, ReplaySettings(progress=False, rerun_path=rrd))
print(json.dumps({'error': result.counters['rerun_error'], 'rrd': os.path.exists(rrd),
                  'blocks': result.counters['comparator_blocks'],
                  'resonances': len(result.resonances)}))
"""


@pytest.mark.slow
def test_a_dashboard_process_that_dies_costs_the_rrd_only(tmp_path):
    """The replay goes on: no partial .rrd left, the error in the counters and on stderr."""
    simulator = RigSimulator(CONFIG, truth_perturb=0.05, sample_rate_hz=FS, seed=5)
    bag = write_bag(tmp_path / 'bag', records(simulator.synthesize('runup:500:3300:12s')))
    rrd = tmp_path / 'report' / 'replay.rrd'
    done = subprocess.run([sys.executable, '-c', DYING, str(bag), CONFIG, str(rrd)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report['error'].startswith('replay dashboard process failed: it ended without '
                                      'finishing the .rrd'), report
    assert report['rrd'] is False and not rrd.exists()
    assert report['blocks'] >= 20 and report['resonances'] >= 1
    assert f'{rrd} removed, the replay goes on without it' in done.stderr


def _failing_view(path, prediction, options):
    raise RotorModelError(f'rerun_path {path}: the .rrd cannot be written (test)')


def test_shown_output_keeps_what_the_view_logs_only():
    """The last frame of each kind, the spectrum up to max_freq_hz without PSD and samples."""
    freqs = np.linspace(0.0, 5000.0, 5001)
    frames = [SpectrumFrame(k, k, freqs, np.full((freqs.size, 2), float(k)),
                            np.ones((freqs.size, 2)), np.ones((4096, 2))) for k in (1, 2)]
    out = ComparatorOutput(spectra=frames, overall=[[], []], channels=('a', 'b'))
    [frame] = shown(out, 1000.0).spectra
    assert frame.stamp_ns == 2 and frame.freqs_hz.size == 1001 and frame.freqs_hz[-1] == 1000.0
    np.testing.assert_array_equal(frame.amplitude, frames[1].amplitude[:1001])
    assert frame.psd.size == 0 and frame.segment.size == 0
    assert shown(out, 1000.0).channels == ('a', 'b') and len(shown(out, 1000.0).overall) == 1
