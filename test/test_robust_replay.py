"""
Replay under hostile recordings and interruptions.

Bounds first: one far-future stamp, a 1e9 rad/s speed and a channel renamed
mid-bag are rejected or absorbed and counted, the rest of the bag is used.
Crash safety: the report folder is replaced atomically (a failed run leaves
the previous report as it was and no partial file), SIGINT/SIGTERM stop the
replay cleanly and end the order-tracking process, and a result cut off
mid-send falls back to tracking the orders in the main process. The signal
tests wait for events (the child process exists), not for time.
"""
from dataclasses import replace
import json
import os
import pickle
import signal
import subprocess
import sys
import time

from helpers import records, START_NS, write_bag
from helpers import REPLAY_CONFIG as CONFIG
from helpers import REPLAY_FS as FS
from helpers import REPLAY_PERTURB as PERTURB
from helpers import REPLAY_SETTINGS as SETTINGS
import numpy as np
import pytest
from rotor_monitor.cli import main as cli_main
from rotor_monitor.offline.replay import replay, REPORT_FILES
from rotor_monitor.offline.report import missing_text
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.sim.simulator import RigSimulator

S = 1_000_000_000


@pytest.fixture(scope='module')
def run10():
    """Return a 10 s run-up of the example rig's true rig (simulator)."""
    simulator = RigSimulator(CONFIG, truth_perturb=PERTURB, sample_rate_hz=FS, seed=3)
    return simulator.synthesize('runup:500:3300:10s')


@pytest.fixture(scope='module')
def clean_bag(run10, tmp_path_factory):
    """Return (bag path, replay result) of the complete run."""
    bag = write_bag(tmp_path_factory.mktemp('clean') / 'bag', records(run10), 'mcap')
    return bag, replay(bag, CONFIG, replace(SETTINGS, parallel=False))


def first_after(items, kind, t_s):
    """Return the index of the first record of ``kind`` stamped after ``t_s`` into the run."""
    return next(i for i, r in enumerate(items)
                if isinstance(r, kind) and r.stamp_ns > START_NS + t_s * S)


@pytest.mark.slow
@pytest.mark.parametrize('parallel', [False, True])
def test_one_far_future_stamp_is_rejected_and_counted(run10, clean_bag, tmp_path, parallel):
    """A block stamped +1e6 s: one rejection, the run's true span, the same alarm history."""
    items = records(run10)
    i = first_after(items, VibrationBlock, 4.0)
    items[i] = replace(items[i], stamp_ns=items[i].stamp_ns + 10 ** 6 * S)
    bag = write_bag(tmp_path / 'bag', items, 'mcap')
    result = replay(bag, CONFIG, replace(SETTINGS, parallel=parallel))
    _, clean = clean_bag
    assert result.counters['rejected'] == {'vibration': {'future_stamp': 1}}
    assert result.duration_s == pytest.approx(clean.duration_s, abs=0.01)
    assert result.coverage.blocks == clean.coverage.blocks - 1
    assert result.counters['comparator_blocks'] == clean.counters['comparator_blocks'] - 1
    assert result.counters['tick_gaps_skipped'] == 0
    assert {e.source for e in result.events} == {e.source for e in clean.events}
    assert result.measured_range_rpm == pytest.approx(clean.measured_range_rpm)
    assert 'Input not used: 1 vibration future_stamp' in ' '.join(missing_text(result))


@pytest.mark.slow
def test_an_absurd_speed_is_rejected_before_any_allocation(run10, clean_bag, tmp_path):
    """1e9 rad/s (once 22 GB) is an implausible speed: counted, the run analysed as without it."""
    items = records(run10)
    i = first_after(items, SpeedSample, 4.0)
    items[i] = replace(items[i], velocity_rad_s=np.array([1e9]))
    bag = write_bag(tmp_path / 'bag', items, 'mcap')
    result = replay(bag, CONFIG, replace(SETTINGS, parallel=True))
    _, clean = clean_bag
    assert result.counters['rejected'] == {'speed': {'implausible_speed': 1}}
    assert result.measured_range_rpm == pytest.approx(clean.measured_range_rpm)
    assert result.counters['order_process_error'] == ''


@pytest.mark.slow
def test_a_channel_renamed_mid_bag_keeps_the_first_half(run10, clean_bag, tmp_path):
    """Sensors renamed after 5 s: the whole run is read, both names have their levels."""
    items = [replace(r, channels=tuple(c + '_new' for c in r.channels))
             if isinstance(r, VibrationBlock) and r.stamp_ns > START_NS + 5 * S else r
             for r in records(run10)]
    bag = write_bag(tmp_path / 'bag', items, 'mcap')
    result = replay(bag, CONFIG, replace(SETTINGS, parallel=False))
    _, clean = clean_bag
    assert not result.coverage.damaged
    assert result.duration_s == pytest.approx(clean.duration_s, abs=0.01)
    assert len(result.channels) == 2 * len(run10.sensors)
    t, values = result.overall.rows()
    old = values[:, :len(run10.sensors)]
    new = values[:, len(run10.sensors):]
    early, late = t < START_NS + 5 * S, t > START_NS + 6 * S
    assert np.isfinite(old[early]).all() and np.isnan(new[early]).all()
    assert np.isfinite(new[late]).all()
    assert result.store.count.sum() > 0  # the order tracks of the first half are kept


def replay_cli(bag, out, *extra):
    """Return the argument list of a quiet rotor-monitor replay."""
    return ['replay', bag, '--config', CONFIG, '--report', str(out), '--quiet',
            '--params-file', PARAMS, '--no-catalog', *extra]


PARAMS = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data',
                      'robust_replay_params.yaml')


def old_report(out):
    """Write a previous report into ``out``; return its files' contents."""
    out.mkdir(parents=True, exist_ok=True)
    contents = {'report.html': 'old report', 'summary.json': '{"old": true}',
                'replay.rrd': 'old rrd'}
    for name, text in contents.items():
        (out / name).write_text(text)
    return contents


def assert_untouched(out, contents):
    """Assert the previous report is as it was and no partial sibling folder is left."""
    assert {p.name: p.read_text() for p in out.iterdir()} == contents
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f'.{out.name}.')]
    assert leftovers == []


@pytest.mark.slow
def test_a_failed_report_leaves_the_previous_one_untouched(
        clean_bag, tmp_path, monkeypatch, capsys):
    """write_report failing after summary.json: old report intact, no partial files."""
    import rotor_monitor.offline.report as report
    bag, _ = clean_bag
    out = tmp_path / 'report'
    contents = old_report(out)
    real = report.write_report

    def fail_half_way(result, outdir, parallel=False):
        real(result, outdir, parallel)
        raise OSError('disk full (simulated) after summary.json')
    monkeypatch.setattr(report, 'write_report', fail_half_way)
    with pytest.raises(OSError):
        cli_main(replay_cli(bag, out, '--single-process'))
    assert_untouched(out, contents)
    assert 'no report written, the previous report' in capsys.readouterr().err
    monkeypatch.setattr(report, 'write_report', real)
    # A successful run replaces the whole folder: no old file beside the new ones.
    assert cli_main(replay_cli(bag, out, '--single-process')) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(REPORT_FILES)
    assert 'old' not in json.loads((out / 'summary.json').read_text())


def children(pid):
    """Return the pids of the live child processes of ``pid`` (from /proc)."""
    found = []
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat') as stream:
                    fields = stream.read().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != 'Z':
                found.append(int(entry))
    return found


def alive(pid):
    """Return True while ``pid`` exists and is not a zombie."""
    try:
        with open(f'/proc/{pid}/stat') as stream:
            return stream.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir('/proc'), reason='needs /proc to find the child')
@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_replay_cleanly(clean_bag, tmp_path, signum):
    """Ctrl-C / SIGTERM while the order process runs: exit 130, no orphan, old report kept."""
    bag, _ = clean_bag
    out = tmp_path / 'report'
    contents = old_report(out)
    proc = subprocess.Popen([sys.executable, '-m', 'rotor_monitor.cli', *replay_cli(bag, out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, MPLBACKEND='Agg'))
    try:
        helpers = []
        deadline = time.monotonic() + 120  # bounds a failing test only
        while not helpers and proc.poll() is None and time.monotonic() < deadline:
            helpers = children(proc.pid)
            time.sleep(0.01)
        assert helpers, 'the replay never started its order-tracking process'
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert 'Traceback' not in err
    assert 'interrupted; no report written, the previous report' in err
    assert not any(alive(pid) for pid in helpers)
    assert_untouched(out, contents)


@pytest.mark.slow
def test_a_result_cut_off_mid_send_falls_back(clean_bag, monkeypatch, caplog):
    """The order process killed while sending its result: no traceback, orders tracked here."""
    import rotor_monitor.offline.order_replay as order_replay
    bag, clean = clean_bag

    def dies_mid_send(conn, *args):
        data = pickle.dumps(('ok', b'x' * 100000))
        conn._send(len(data).to_bytes(4, 'big', signed=True) + data[:5000])  # half a message
        os._exit(9)
    monkeypatch.setattr(order_replay, '_order_worker', dies_mid_send)
    result = replay(bag, CONFIG, replace(SETTINGS, parallel=True))
    assert 'exit code -9' in result.counters['order_process_error'] or \
        'exit code 9' in result.counters['order_process_error']
    assert 'tracking the orders in this process instead' in caplog.text
    assert result.store.count.sum() == clean.store.count.sum()
