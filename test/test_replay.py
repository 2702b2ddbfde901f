"""
End-to-end replay: simulator bags of a perturbed 'true rig' against the model's predictions.

The simulator's true rig has every stiffness 5 % higher than the model, so
its natural frequencies (and critical speeds) are about sqrt(1.05) higher;
the replay must find the true rig's critical speeds within 2 % and report
model errors of that size.
"""
from dataclasses import replace
import json
import math
import os

from helpers import records, START_NS, write_bag
from helpers import REPLAY_CONFIG as CONFIG
from helpers import REPLAY_FS as FS
from helpers import REPLAY_PERTURB as PERTURB
from helpers import REPLAY_SETTINGS as SETTINGS
import numpy as np
import pytest
from rotor_model.campbell import campbell
from rotor_monitor.analysis.comparator import Comparator
from rotor_monitor.analysis.prediction import compute_prediction
from rotor_monitor.cli import main as cli_main
from rotor_monitor.ingest.can_codec import RigCodec
from rotor_monitor.ingest.sources import BagSource
from rotor_monitor.offline.replay import replay, ReplaySettings
from rotor_monitor.offline.report import write_report
from rotor_monitor.records import SpeedSample
from rotor_monitor.ros.messages import decode_prediction, encode_prediction
from rotor_monitor.shipped import config_path
from rotor_monitor.sim.simulator import channel_map_for, RigSimulator, run_frames
import yaml

PROFILE = 'runup:500:3300:40s'


@pytest.fixture(scope='module')
def simulated():
    """Return (simulator, run) of the example rig's true rig (+5 % stiffness)."""
    simulator = RigSimulator(CONFIG, truth_perturb=PERTURB, sample_rate_hz=FS, seed=3)
    return simulator, simulator.synthesize(PROFILE)


def true_critical_speeds(simulator):
    """Return the true rig's critical speeds (rotor_model campbell on the perturbed model)."""
    speeds = np.linspace(0.0, 4000.0, 41) * 2 * math.pi / 60
    return campbell(simulator.truth, speeds, count=8).critical_speeds


@pytest.fixture(scope='module')
def clean(simulated, tmp_path_factory):
    """Replay of a complete sqlite3 bag of our topics, with the report written."""
    _, run = simulated
    root = tmp_path_factory.mktemp('clean')
    bag = write_bag(root / 'bag', records(run), 'sqlite3')
    settings = ReplaySettings(comparator=SETTINGS.comparator, progress=False,
                              rerun_path=str(root / 'report' / 'replay.rrd'))
    result = replay(bag, CONFIG, settings)
    doc = write_report(result, root / 'report')
    return result, doc, root, bag


@pytest.mark.slow
def test_measured_critical_speeds_match_true_rig(simulated, clean):
    """Every matched critical is within 2 % of the true rig's; model errors show the 5 %."""
    simulator, _ = simulated
    result, _, _, _ = clean
    truth = true_critical_speeds(simulator)
    matched = [c for c in result.comparisons if c.status == 'matched']
    assert len(matched) >= 6
    expected_error = 100.0 * (1.0 / math.sqrt(1.0 + PERTURB) - 1.0)   # -2.4 %
    errors = []
    for c in matched:
        same = [t for t in truth if t.order == c.predicted.order
                and t.mode_index == c.predicted.mode_index]
        true_rpm = min(same, key=lambda t: abs(t.rpm - c.measured.rpm)).rpm
        assert c.measured.rpm == pytest.approx(true_rpm, rel=0.02)
        errors.append(c.error_pct)
        assert abs(c.error_pct - expected_error) < 1.5
    assert np.median(errors) == pytest.approx(expected_error, abs=0.5)
    assert result.unpaired == []


@pytest.mark.slow
def test_alarm_history_is_the_comparator_core_history(clean):
    """The replay's alarm events equal those of a Comparator fed the bag with 0.1 s ticks."""
    result, _, _, bag = clean
    comparator = Comparator(SETTINGS.comparator)
    prediction = decode_prediction(*encode_prediction(compute_prediction(CONFIG)))
    events = list(comparator.on_prediction(prediction).events)
    tick = None
    source = BagSource(bag, rate=0.0)
    for item in source:
        stamp = source.time_ns
        tick = (stamp // 100_000_000 + 1) * 100_000_000 if tick is None else tick
        while tick <= stamp:
            events += comparator.tick(tick).events
            tick += 100_000_000
        step = comparator.on_speed if isinstance(item, SpeedSample) else comparator.on_vibration
        events += step(item).events
    key = [(e.stamp_ns, e.source, e.level, e.kind, e.message) for e in events]
    assert key == [(e.stamp_ns, e.source, e.level, e.kind, e.message) for e in result.events]
    kinds = {e.kind for e in result.events}
    assert 'critical_pass' in kinds


def assert_same_replay(one, other):
    """Two ReplayResults of one bag have the same alarms, order tracks and resonances."""
    assert [(e.stamp_ns, e.source, e.level, e.kind, e.message) for e in one.events] == \
        [(e.stamp_ns, e.source, e.level, e.kind, e.message) for e in other.events]
    for name in ('count', 'rpm_sum', 'vector_sum', 'modulus_sum'):
        np.testing.assert_array_equal(getattr(one.store, name), getattr(other.store, name))
    np.testing.assert_array_equal(one.order_map.amplitude_sum, other.order_map.amplitude_sum)
    np.testing.assert_array_equal(one.time_at_speed_s, other.time_at_speed_s)
    np.testing.assert_array_equal(one.cascade.amplitude_sum, other.cascade.amplitude_sum)
    assert one.measured_range_rpm == other.measured_range_rpm
    assert one.counters['order_tracking'] == other.counters['order_tracking']
    assert [(c.status, c.measured and c.measured.rpm) for c in one.comparisons] == \
        [(c.status, c.measured and c.measured.rpm) for c in other.comparisons]


@pytest.mark.slow
def test_one_process_gives_the_two_process_result(clean):
    """Order tracking in this process instead of a second one, no .rrd: the same replay."""
    result, _, _, bag = clean
    single = replay(bag, CONFIG, ReplaySettings(comparator=SETTINGS.comparator, progress=False,
                                                parallel=False))
    assert result.counters['processes'] == 2 and single.counters['processes'] == 1
    # With the .rrd the comparator also computed its order amplitudes: no alarm changes.
    assert_same_replay(single, result)


@pytest.mark.slow
def test_a_failed_order_process_loses_nothing(clean, monkeypatch, caplog):
    """If the second process dies, the orders are tracked in this one: the same replay."""
    import rotor_monitor.offline.order_replay as order_replay
    result, _, _, bag = clean
    monkeypatch.setattr(order_replay, '_order_worker', lambda *args: os._exit(3))
    again = replay(bag, CONFIG, ReplaySettings(comparator=SETTINGS.comparator, progress=False))
    assert 'exit code 3' in again.counters['order_process_error']
    assert 'tracking the orders in this process instead' in caplog.text
    assert_same_replay(again, result)


@pytest.mark.slow
def test_report_files_hold_the_same_numbers(clean):
    """summary.json matches the result; report.html is self-contained; replay.rrd is readable."""
    result, doc, root, bag = clean
    with open(root / 'report' / 'summary.json') as stream:
        saved = json.load(stream)
    rows = saved['critical_speed_comparison']
    assert [r['measured_rpm'] for r in rows] == [
        c.measured.rpm if c.measured else None for c in result.comparisons]
    assert saved['missing'] == []
    prov = saved['provenance']
    assert prov['config']['sha256'] and prov['message_count'] == sum(
        t['messages'] for t in prov['topics'])
    assert {t['topic'] for t in prov['topics']} == {'/speed', '/vibration'}
    page = (root / 'report' / 'report.html').read_text()
    assert page.count('data:image/png;base64,') >= 6 and 'src="http' not in page
    matched = next(c for c in result.comparisons if c.status == 'matched')
    assert f'{matched.measured.rpm:.0f}' in page
    from rerun.chunk import RrdReader
    rrd = root / 'report' / 'replay.rrd'
    assert os.path.getsize(rrd) > 10000
    rows = {}
    for chunk in RrdReader(str(rrd)).stream():
        rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    assert any(e.startswith('/campbell') for e in rows)
    # Spectra through the whole run (one per RERUN_SPECTRUM_S of bag time), not only at alarms.
    from rotor_monitor.offline.replay import RERUN_SPECTRUM_S, RERUN_WATERFALL_S
    sensor = result.channels[0]
    assert rows[f'/spectrum/{sensor}'] >= 0.8 * result.duration_s / RERUN_SPECTRUM_S
    assert rows[f'/waterfall/time/{sensor}'] <= result.duration_s / RERUN_WATERFALL_S + 2
    assert rows['/speed/xhd'] >= 4 * result.duration_s


@pytest.mark.slow
def test_gaps_dropout_and_truncated_end_are_reported(simulated, tmp_path):
    """A hole, a flat-lined sensor and a cut-off end: what is there is analysed, the rest named."""
    _, run = simulated
    items = records(run, gap_s=(10.0, 12.0), flat=(2, 15.0, 20.0))
    bag = write_bag(tmp_path / 'bag', items, 'mcap')
    mcap = next(p for p in os.listdir(bag) if p.endswith('.mcap'))
    size = os.path.getsize(os.path.join(bag, mcap))
    with open(os.path.join(bag, mcap), 'r+b') as stream:
        stream.truncate(int(size * 0.8))
    result = replay(bag, CONFIG, SETTINGS)
    # The second process finds the dropout itself: its order tracks drop the same columns.
    assert_same_replay(result, replay(bag, CONFIG, replace(SETTINGS, parallel=False)))
    doc = write_report(result, tmp_path / 'report')
    cov = doc['coverage']
    assert 'damaged' in cov['damaged'] and mcap in cov['damaged']
    assert cov['data_end_s'] < 0.85 * 40.0
    gaps = cov['stream_gaps']
    assert len(gaps) == 1
    assert gaps[0]['start_s'] == pytest.approx(10.0, abs=0.6)
    assert gaps[0]['end_s'] == pytest.approx(12.0, abs=0.6)
    flat = cov['sensor_problems'][run.sensors[2]]['flat_blocks']
    assert flat['total_s'] == pytest.approx(5.0, abs=1.1)
    assert set(cov['sensor_problems']) == {run.sensors[2]}
    text = ' '.join(doc['missing'])
    assert 'damage' in text and 'gap' in text and run.sensors[2] in text
    # The run-up up to the damage (about 500 -> 2700 rpm) still gives its critical speeds.
    matched = [c for c in result.comparisons if c.status == 'matched']
    assert len(matched) >= 4
    assert max(c.measured.rpm for c in matched) < result.measured_range_rpm[1]
    assert (tmp_path / 'report' / 'report.html').exists()


@pytest.mark.slow
def test_raw_can_frames_bag_through_the_dbc(simulated, tmp_path):
    """A bag of ros2_socketcan frames decodes through rig.dbc to the same critical speeds."""
    simulator, run = simulated
    codec = RigCodec.from_file(config_path('rig.dbc'),
                               channel_map_for(simulator.config, sample_rate_hz=FS))
    frames = run_frames(run, codec, START_NS / 1e9, simulator.config)
    cut = [f for f in frames if f.timestamp - START_NS / 1e9 < 20.0]
    bag = write_bag(tmp_path / 'frames', cut, 'mcap')
    # rig.dbc says 4096 Hz; this run is sampled at FS, as the simulate command would print.
    result = replay(bag, CONFIG, ReplaySettings(comparator=SETTINGS.comparator,
                                                sample_rate_hz=FS, progress=False))
    assert result.counters['ingest']['sample_frames'] > 1000
    assert result.coverage.blocks > 10 and result.coverage.speed_samples >= 1990
    matched = [c for c in result.comparisons if c.status == 'matched']
    assert len(matched) >= 3
    truth = true_critical_speeds(simulator)
    for c in matched:
        same = [t.rpm for t in truth if t.order == c.predicted.order
                and t.mode_index == c.predicted.mode_index]
        assert min(abs(c.measured.rpm / r - 1.0) for r in same) < 0.02


@pytest.mark.slow
def test_cli_replay_writes_report_and_calibration(clean, tmp_path, capsys):
    """rotor-monitor replay writes the report and a --calibrate-out rotor-model can read."""
    _, _, _, bag = clean
    out = tmp_path / 'out'
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'comparator_node': {'ros__parameters': {
        'nperseg': 2048}}}))
    freqs = tmp_path / 'measured.yaml'
    code = cli_main(['replay', bag, '--config', CONFIG, '--report', str(out), '--quiet',
                     '--no-rerun', '--single-process', '--params-file', str(params),
                     '--calibrate-out', str(freqs)])
    assert code == 0
    assert (out / 'report.html').exists() and (out / 'summary.json').exists()
    with open(out / 'summary.json') as stream:
        assert json.load(stream)['counters']['processes'] == 1
    printed = capsys.readouterr().out
    assert 'matched' in printed
    from rotor_model.studies import load_measured
    modes, speed = load_measured(str(freqs))
    assert len(modes) >= 3 and speed > 0
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({'comparator_node': {'ros__parameters': {'nperseg_x': 1}}}))
    assert cli_main(['replay', bag, '--config', CONFIG, '--report', str(out), '--quiet',
                     '--params-file', str(bad)]) == 2
    assert 'nperseg_x' in capsys.readouterr().err
    assert cli_main(['replay', str(tmp_path / 'nope'), '--config', CONFIG, '--report',
                     str(out), '--quiet']) == 2
