"""The dashboard: what a comparator run logs, read back from the .rrd; queue and offline paths."""
import socket

from helpers import read_rrd, rows, S, sample_prediction
import numpy as np
from rerun.chunk import RrdReader
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig
from rotor_monitor.analysis.dsp import SpectrumConfig
from rotor_monitor.records import AlarmEvent, SpeedSample, VibrationBlock, WARN
from rotor_monitor.views.rerun_view import RerunSinks, RerunView


def column(batches, name):
    """Return the instances of one scalar component column over all rows as an array."""
    return np.array([v for row in rows(batches, name) for v in row], dtype=float)


def test_dashboard_gets_speed_spectrum_campbell_and_alarm_log(tmp_path):
    """A 1x sine at 1500 rpm shows as a 25 Hz spectrum line, order track, Campbell, alarm log."""
    path = str(tmp_path / 'cell.rrd')
    view = RerunView(RerunSinks(save_path=path), recording_id='test')
    comp = Comparator(ComparatorConfig(spectrum=SpectrumConfig(nperseg=2048, averages=2)))
    pred = sample_prediction(48.0)
    view.submit(pred)
    comp.on_prediction(pred)
    fs, rpm = 5120.0, 1500.0
    omega = rpm * 2 * np.pi / 60
    t = np.arange(int(4 * fs)) / fs
    x = np.column_stack([0.8 * np.cos(omega * t), 0.2 * np.cos(omega * t)]).astype(np.float32)
    for k in range(0, x.shape[0], 1024):
        stamp = int(t[k] * S)
        speed = SpeedSample(stamp, ('engine',), np.array([omega]), np.array([omega * t[k]]))
        view.submit(speed)
        comp.on_speed(speed)
        block = VibrationBlock(stamp, fs, ('de_y', 'de_z'), x[k:k + 1024])
        view.submit(block)
        view.submit(comp.on_vibration(block))
    view.submit(AlarmEvent(4 * S, 'critical_speed', WARN, 'critical_pass', 'run-up through x'))
    view.close()
    assert view.dropped == 0 and view.logged == 2 + 3 * 20
    assert RrdReader(path).blueprints(), 'the dashboard layout (blueprint) was not sent'
    got = read_rrd(path)
    np.testing.assert_allclose(column(got['/speed/engine'], 'Scalars:scalars'), rpm)
    signal = column(got['/signal/de_y'], 'Scalars:scalars')
    assert signal.size == 20 * len(range(0, 1024, 10)) and abs(signal.max() - 0.8) < 0.01
    # The abscissa goes with the first spectrum only (the viewer joins it at its latest time).
    spectra = got['/spectrum/de_y']
    values = np.array(rows(spectra, 'BarChart:values')[-1][0]['buffer'])
    freqs = np.array(rows(spectra, 'BarChart:abscissa')[-1][0]['buffer'])
    assert abs(freqs[np.argmax(values)] - 25.0) < 2.5 and abs(values.max() - 0.8) < 0.05
    amp_1x = column(got['/orders/de_y/1x'], 'Scalars:scalars')
    np.testing.assert_allclose(amp_1x, 0.8 / omega * 1e3, rtol=0.01)
    assert '/order_tracks/de_y/1x' in got and '/waterfall/speed/de_y' in got
    strip = rows(got['/campbell/modes/0'], 'LineStrips2D:strips')[-1][0]
    np.testing.assert_allclose(strip, [[0.0, 48.0], [6000.0, 48.0]])
    texts = [t for row in rows(got['/alarms/log'], 'TextLog:text') for t in row]
    assert any('run-up through x' in str(s) for s in texts)
    critical = rows(got['/campbell/critical_speeds'], 'Points2D:positions')[-1]
    np.testing.assert_allclose(critical, [[2880.0, 48.0]])


def test_waterfall_images_are_logged_at_their_period(tmp_path):
    """Every spectrum is logged; the waterfall images only once per waterfall_period_s."""
    path = str(tmp_path / 'w.rrd')
    view = RerunView(RerunSinks(save_path=path), start=False, waterfall_period_s=1.0)
    comp = Comparator(ComparatorConfig(spectrum=SpectrumConfig(nperseg=1024, averages=2)))
    comp.on_prediction(sample_prediction(48.0))
    fs, omega = 5120.0, 1500.0 * 2 * np.pi / 60
    frames = 0
    for k in range(40):  # 8 s of 0.2 s blocks
        stamp = int(k * 0.2 * S)
        comp.on_speed(SpeedSample(stamp, ('engine',), np.array([omega])))
        x = np.cos(omega * (k * 0.2 + np.arange(1024) / fs))[:, None].astype(np.float32)
        out = comp.on_vibration(VibrationBlock(stamp, fs, ('de_y',), x))
        frames += bool(out.spectra)
        view.log_now(out)
    view.close()
    got = {entity: sum(b.num_rows for b in batches) for entity, batches in read_rrd(path).items()}
    assert got['/spectrum/de_y'] == frames > 30
    assert 7 <= got['/waterfall/time/de_y'] <= 9
    assert 7 <= got['/waterfall/speed/de_y'] <= 9


def test_queue_drops_oldest_and_counts(tmp_path):
    """With the worker not yet running, a full queue drops the oldest records and counts them."""
    view = RerunView(RerunSinks(save_path=str(tmp_path / 'q.rrd')), queue_size=4, start=False)
    for k in range(10):
        view.submit(SpeedSample(k * S, ('engine',), np.array([float(k)])))
    assert view.dropped == 6
    view.start()
    view.close()
    speeds = column(read_rrd(str(tmp_path / 'q.rrd'))['/speed/engine'], 'Scalars:scalars')
    np.testing.assert_allclose(speeds * 2 * np.pi / 60, [6.0, 7.0, 8.0, 9.0])


def test_log_now_logs_everything_in_the_caller_thread(tmp_path):
    """Offline logging: no queue, nothing dropped, a bad record reported in the alarm log."""
    path = str(tmp_path / 'offline.rrd')
    view = RerunView(RerunSinks(save_path=path), queue_size=4, start=False)
    for k in range(10):
        view.log_now(SpeedSample(k * S, ('engine',), np.array([float(k)])))
    view.log_now('not a record')
    view.close()
    assert view.dropped == 0 and view.logged == 10
    got = read_rrd(path)
    speeds = column(got['/speed/engine'], 'Scalars:scalars')
    np.testing.assert_allclose(speeds * 2 * np.pi / 60, np.arange(10.0))
    texts = [str(t) for row in rows(got['/alarms/log'], 'TextLog:text') for t in row]
    assert any('cannot log str' in t for t in texts)


def listening_addresses(port):
    """Return the IPv4 addresses (hex, /proc/net/tcp) listening on ``port``."""
    with open('/proc/net/tcp') as f:
        rows = [line.split() for line in f.readlines()[1:]]
    return {r[1].split(':')[0] for r in rows if r[3] == '0A' and int(r[1].split(':')[1], 16)
            == port}


def test_grpc_sink_listens_on_loopback_only(tmp_path):
    """The gRPC sink serves on 127.0.0.1 only, next to the .rrd file, and stops on close."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    path = str(tmp_path / 'both.rrd')
    view = RerunView(RerunSinks(serve_grpc=True, grpc_port=port, save_path=path))
    try:
        assert view.url == f'rerun+http://127.0.0.1:{port}/proxy'
        assert listening_addresses(port) == {'0100007F'}  # 127.0.0.1, not 0.0.0.0
        view.submit(SpeedSample(S, ('engine',), np.array([100.0])))
    finally:
        view.close()
    assert listening_addresses(port) == set()
    speeds = column(read_rrd(path)['/speed/engine'], 'Scalars:scalars')
    np.testing.assert_allclose(speeds, 100.0 * 60 / (2 * np.pi))
