"""The dashboard's columns: tensors built in Arrow at once are rerun's own; bar axes sent once."""
from helpers import read_rrd, rows, S
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rotor_monitor.views.rerun_columns import BARS, ColumnBuffer, image, tensor_batch


def _rerun_own(arrays, names=None):
    """Return rerun-sdk's own TensorData arrow rows for ``arrays`` (rr.Tensor, one each)."""
    return pa.concat_arrays([rr.Tensor(a, dim_names=names).as_component_batches()[0]
                             .as_arrow_array() for a in arrays])


@pytest.mark.parametrize('dtype, shapes, names', [
    (np.float64, [(410,), (410,), (7,)], None),
    (np.float16, [(1, 5), (3, 5), (200, 512)], ('frame', 'frequency')),
    (np.float32, [(2, 2)], ('speed_bin', 'frequency'))])
def test_tensor_batch_is_what_rerun_builds_one_tensor_at_a_time(dtype, shapes, names):
    """Every row (shape, dimension names, buffer and its dtype) equals rerun's own conversion."""
    rng = np.random.default_rng(3)
    arrays = [rng.normal(size=shape).astype(dtype) for shape in shapes]
    got = tensor_batch(arrays, names).as_arrow_array()
    want = _rerun_own(arrays, names)
    assert got.type == want.type
    assert got.equals(want)


def test_a_change_of_dtype_sends_the_rows_so_far_first(tmp_path):
    """Spectra that turn float32 mid-run: both kinds of rows arrive, each in its dtype."""
    path = str(tmp_path / 'dtypes.rrd')
    rec = rr.RecordingStream('test', recording_id='dtypes')
    rec.set_sinks(rr.FileSink(path))
    columns = ColumnBuffer(rec, rows=100)
    for k in range(6):
        columns.add('spectrum/x', BARS, k * S, np.full(3, k, np.float64 if k < 4 else np.float32))
    columns.flush()
    rec.flush()
    rec.disconnect()
    cells = [row[0]['buffer'] for row in rows(read_rrd(path)['/spectrum/x'], 'BarChart:values')]
    assert sorted(cells) == [[float(k)] * 3 for k in range(6)]


def test_tensor_batch_refuses_mixed_or_integer_dtypes():
    """One float dtype per batch: anything else is a one-line error naming the dtypes."""
    with pytest.raises(TypeError, match=r'float16.*float64'):
        tensor_batch([np.zeros(3, np.float64), np.zeros(3, np.float16)])
    with pytest.raises(TypeError, match='int64'):
        tensor_batch([np.zeros(3, np.int64)])


def test_bar_abscissa_goes_with_the_first_row_and_when_it_changes(tmp_path):
    """A BarChart's frequency axis is sent with its first row and again only when it changes."""
    path = str(tmp_path / 'bars.rrd')
    rec = rr.RecordingStream('test', recording_id='bars')
    rec.set_sinks(rr.FileSink(path))
    columns = ColumnBuffer(rec, rows=4)
    axis, finer = np.arange(5.0), np.arange(5.0) / 2
    for k in range(10):
        columns.add_bars('spectrum/x', k * S, np.full(5, float(k)), axis if k < 6 else finer)
        columns.add('waterfall/x', image(('frame', 'frequency')), k * S, np.zeros((k + 1, 3)))
    columns.flush()
    rec.flush()
    rec.disconnect()
    got = read_rrd(path)
    batches = got['/spectrum/x']
    stamps = [t for b in batches for t in b.column('stamp').cast('int64').to_pylist()]
    values = {t: v[0]['buffer'] for b in batches
              for t, v in zip(b.column('stamp').cast('int64').to_pylist(),
                              b.column('BarChart:values').to_pylist())}
    assert sorted(stamps) == [k * S for k in range(10)]
    assert all(values[k * S] == [float(k)] * 5 for k in range(10))
    axes = {t: v[0]['buffer'] for b in batches if 'BarChart:abscissa' in b.schema.names
            for t, v in zip(b.column('stamp').cast('int64').to_pylist(),
                            b.column('BarChart:abscissa').to_pylist()) if v is not None}
    assert axes == {0: list(axis), 6 * S: list(finer)}
    images = rows(got['/waterfall/x'], 'Tensor:data')
    assert sorted(row[0]['shape'][0] for row in images) == list(range(1, 11))
    assert len(got['/waterfall/x']) == 3  # rows 4 a send: 4 + 4 + the 2 flushed
    assert {tuple(row[0]['names']) for row in images} == {('frame', 'frequency')}
    assert BARS([np.zeros(2)])[0].component_descriptor() == rr.BarChart.descriptor_values()
