"""Fast replay.rrd: time series, spectra and images go out as columns, with the same content."""
from helpers import read_rrd, rows, S, sample_prediction
import numpy as np
import pytest
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig
from rotor_monitor.analysis.dsp import SpectrumConfig
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.views.rerun_view import RerunSinks, RerunView

SERIES = ('/speed/engine', '/overall/de_y/velocity_rms_mm_s', '/orders/de_y/1x',
          '/orders/de_z/1x', '/order_tracks/de_y/1x')
# Tensor rows: the spectra (BarChart values) and the waterfall images.
TENSORS = {'/spectrum/de_y': 'BarChart:values', '/spectrum/de_z': 'BarChart:values',
           '/waterfall/time/de_y': 'Tensor:data', '/waterfall/speed/de_z': 'Tensor:data'}


def _feed(view):
    """Log a 1000 -> 2500 rpm sweep through a comparator into ``view`` (offline path)."""
    comp = Comparator(ComparatorConfig(spectrum=SpectrumConfig(nperseg=1024, averages=2)))
    pred = sample_prediction(48.0)
    comp.on_prediction(pred)
    view.log_now(pred)
    fs = 5120.0
    for k in range(30):  # 6 s of 0.2 s blocks
        t = k * 0.2 + np.arange(1024) / fs
        omega = (1000.0 + 250.0 * t) * np.pi / 30.0
        stamp = int(k * 0.2 * S)
        speed = SpeedSample(stamp, ('engine',), np.array([omega[0]]))
        comp.on_speed(speed)
        view.log_now(speed)
        x = np.column_stack([np.cos(omega * t), 0.3 * np.cos(2 * omega * t)]).astype(np.float32)
        view.log_now(comp.on_vibration(VibrationBlock(stamp, fs, ('de_y', 'de_z'), x)))
    view.close()


def _stamps(batches):
    """Return the ``stamp`` of every row of ``batches`` (ns)."""
    return np.array([t for b in batches for t in b.column('stamp').cast('int64').to_pylist()])


def _tensors(path):
    """Return {entity: [(stamp ns, shape, dim names, values)]} of the TENSORS, in time order."""
    got = read_rrd(path)
    out = {}
    for entity, name in TENSORS.items():
        batches = got[entity]
        cells = [row[0] for b in batches for row in b.column(name).to_pylist()]
        out[entity] = sorted((int(t), c['shape'], c['names'], c['buffer'])
                             for t, c in zip(_stamps(batches), cells))
    return out


def _series(path):
    """Return {entity: (stamps ns, values)} of the time series in an .rrd, in time order."""
    got = read_rrd(path)
    out = {}
    for entity in SERIES:
        batches = got[entity]
        stamps = _stamps(batches)
        name = 'Points2D:positions' if 'order_tracks' in entity else 'Scalars:scalars'
        values = rows(batches, name)
        order = np.argsort(stamps, kind='stable')
        out[entity] = (stamps[order], np.array(values, dtype=float)[order])
    return out


@pytest.mark.slow
@pytest.mark.parametrize('column_rows', [7, 4096])
def test_columns_hold_what_one_log_per_sample_held(tmp_path, monkeypatch, column_rows):
    """The same speed, levels, orders, tracks, spectra, images as one log a row, in columns."""
    reference = str(tmp_path / 'logged.rrd')
    _feed(RerunView(RerunSinks(save_path=reference), start=False, waterfall_period_s=0.0))
    batched = str(tmp_path / 'columns.rrd')
    view = RerunView(RerunSinks(save_path=batched), start=False, column_rows=column_rows,
                     waterfall_period_s=0.0)
    logged = []
    log = view.rec.log
    monkeypatch.setattr(view.rec, 'log', lambda entity, *a, **k: (logged.append(entity),
                                                                  log(entity, *a, **k)))
    _feed(view)
    want, got = _series(reference), _series(batched)
    for entity in SERIES:
        assert want[entity][0].size > 5, entity
        np.testing.assert_array_equal(got[entity][0], want[entity][0], err_msg=entity)
        np.testing.assert_allclose(got[entity][1], want[entity][1], rtol=1e-12, err_msg=entity)
    want, got = _tensors(reference), _tensors(batched)
    for entity in TENSORS:
        assert len(want[entity]) > 5, entity
        assert got[entity] == want[entity], entity
    assert not {'speed/engine', 'overall/de_y/velocity_rms_mm_s', 'orders/de_y/1x',
                'order_tracks/de_y/1x', 'spectrum/de_y', 'waterfall/time/de_y'} & set(logged)
    assert any(entity.startswith('campbell/') for entity in logged)
