"""
Rows of the dashboard sent as columns: one ``send_columns`` call for many rows.

What a Rerun log call costs is the call, not the values: building the
Arrow arrays in Python, then handing them over. :class:`ColumnBuffer`
keeps the rows of each entity (a time stamp and a value) until it has
``rows`` of them, or ``MAX_VALUES`` numbers, then sends them in one call.

Kinds of rows (the value each takes):

* :data:`SCALAR` a float (``Scalars``);
* :data:`POINT` an (x, y) pair (``Points2D``, one point, radius TRACK_RADIUS);
* :data:`BARS` a 1-D array (``BarChart`` values; :meth:`ColumnBuffer.add_bars`
  sends the abscissa with the first row of an entity and again when it
  changes — the viewer joins each component at its latest time, so it is
  not repeated);
* ``image(dim_names)`` a 2-D array (``Tensor`` with those dimension names);
* :data:`TEXT` a (text, level) pair (``TextLog``; level a ``rr.TextLogLevel``);
* ``marks(colour, radius)`` a (positions (k, 2), labels or None) pair
  (``Points2D`` of k points, any k, in one colour and radius).

rerun-sdk 0.41 converts tensors one at a time in Python (about 0.7 ms
each, refusing batches): :func:`tensor_batch` builds the Arrow column of
many tensors at once, in the layout of ``rr.components.TensorDataBatch``.
"""
from collections.abc import Sequence
from functools import partial
from typing import Any, Callable, Optional

import numpy as np
import pyarrow as pa
import rerun as rr

# Radius of an order-track point (negative: UI points, as rr.Radius.ui_points).
TRACK_RADIUS = -1.5
# Numbers pending per entity at most (8 MB of float64): a long replay's images do not pile up.
MAX_VALUES = 1 << 20

TENSOR_TYPE = rr.components.TensorDataBatch._ARROW_DATATYPE
_SHAPE = TENSOR_TYPE.field('shape').type
_NAMES = TENSOR_TYPE.field('names').type
_BUFFER = TENSOR_TYPE.field('buffer').type
# numpy dtype -> the name of its TensorBuffer union variant.
_VARIANT = {np.dtype(np.float16): 'F16', np.dtype(np.float32): 'F32',
            np.dtype(np.float64): 'F64'}


def tensor_batch(arrays: Sequence[np.ndarray], names: Optional[Sequence[str]] = None
                 ) -> rr.components.TensorDataBatch:
    """
    Return ``arrays`` (one float dtype, any shapes) as one TensorData batch, a tensor per row.

    ``names`` the dimension names of every tensor (None: unnamed). The
    Arrow layout is the one ``rr.components.TensorDataBatch`` builds for a
    single tensor, so the viewer cannot tell the two apart.
    """
    n = len(arrays)
    dtype = arrays[0].dtype
    if dtype not in _VARIANT or any(a.dtype != dtype for a in arrays):
        raise TypeError(f'tensor_batch: dtypes {sorted({str(a.dtype) for a in arrays})}; '
                        f'one of {sorted(str(d) for d in _VARIANT)} allowed')
    ndims = np.array([a.ndim for a in arrays], np.int32)
    shape = pa.ListArray.from_arrays(
        pa.array(np.concatenate([[0], np.cumsum(ndims)]).astype(np.int32)),
        pa.array(np.concatenate([a.shape for a in arrays]).astype(np.uint64)), type=_SHAPE)
    if names is None:
        dim_names = pa.nulls(n, _NAMES)
    else:
        dim_names = pa.array([list(names)] * n, _NAMES)
    position = [f.name for f in _BUFFER].index(_VARIANT[dtype])
    variant = _BUFFER.field(position)
    sizes = np.array([a.size for a in arrays], np.int64)
    flat = pa.ListArray.from_arrays(
        pa.array(np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32)),
        pa.array(np.concatenate([a.ravel() for a in arrays])), type=variant.type)
    children = [flat if i == position else pa.nulls(0, f.type) for i, f in enumerate(_BUFFER)]
    type_ids = pa.array(np.full(n, _BUFFER.type_codes[position], np.int8))
    offsets = pa.array(np.arange(n, dtype=np.int32))
    buffer = pa.Array.from_buffers(_BUFFER, n, [None, type_ids.buffers()[1], offsets.buffers()[1]],
                                   children=children)
    return rr.components.TensorDataBatch(
        pa.StructArray.from_arrays([shape, dim_names, buffer], fields=list(TENSOR_TYPE)))


# A kind of row: pending values -> the component columns of one send_columns call.
Kind = Callable[[list], Any]


def SCALAR(values: list) -> Any:  # noqa: N802 - a kind, named as the constant it stands for
    """Return floats as a Scalars column."""
    return rr.Scalars.columns(scalars=np.asarray(values, dtype=float))


def POINT(values: list) -> Any:  # noqa: N802
    """Return (x, y) pairs as a Points2D column, one point of radius TRACK_RADIUS a row."""
    return rr.Points2D.columns(positions=np.asarray(values, dtype=float),
                               radii=np.full(len(values), TRACK_RADIUS))


def BARS(values: list) -> Any:  # noqa: N802
    """Return 1-D arrays as a BarChart values column."""
    return [rr.ComponentColumn(rr.BarChart.descriptor_values(), tensor_batch(values))]


def TEXT(values: list) -> Any:  # noqa: N802
    """Return (text, level) pairs as a TextLog column."""
    return rr.TextLog.columns(text=[text for text, _ in values],
                              level=[level for _, level in values])


def _images(values: list, dim_names: Sequence[str]) -> Any:
    return [rr.ComponentColumn(rr.Tensor.descriptor_data(), tensor_batch(values, dim_names))]


def image(dim_names: Sequence[str]) -> Kind:
    """Return the kind of 2-D arrays sent as Tensors with ``dim_names``."""
    return partial(_images, dim_names=tuple(dim_names))


def _marks(values: list, colour: tuple[int, int, int], radius: float) -> Any:
    lengths = [len(positions) for positions, _ in values]
    labelled = [labels for _, labels in values if labels is not None]
    labels = [label for row in labelled for label in row] if labelled else None
    if labels is not None and len(labelled) != len(values):
        raise ValueError('marks: every row has labels, or none has')
    points = rr.Points2D.columns(
        positions=np.concatenate([np.reshape(p, (-1, 2)) for p, _ in values]).astype(float),
        labels=labels).partition(lengths)
    style = rr.Points2D.columns(colors=np.tile(colour, (len(values), 1)).astype(np.uint8),
                                radii=np.full(len(values), radius))
    return [*points, *style]


def marks(colour: tuple[int, int, int], radius: Any) -> Kind:
    """
    Return the kind of point sets sent as Points2D in ``colour`` (sRGB) and ``radius``.

    ``radius`` in scene units, or negative in UI points (``rr.Radius.ui_points``).
    """
    return partial(_marks, colour=colour, radius=float(radius))


def time_column(stamps_ns: Sequence[int] | np.ndarray) -> rr.TimeColumn:
    """Return message times (int ns) as the ``stamp`` timeline column."""
    return rr.TimeColumn('stamp', timestamp=np.asarray(stamps_ns, dtype='datetime64[ns]'))


class ColumnBuffer:
    """
    Rows waiting per entity; ``rows`` (or MAX_VALUES numbers) go in one send_columns call.

    ``rows`` <= 1 sends every row as it comes (a live dashboard). Rows of
    one entity must be of one kind (the first row's). :meth:`flush` sends
    what is pending.
    """

    def __init__(self, rec: rr.RecordingStream, rows: int):
        """Send into the recording ``rec``."""
        self.rec = rec
        self.rows = max(int(rows), 1)
        # entity -> (kind, stamps ns, values, [numbers pending])
        self._pending: dict[str, tuple[Kind, list[int], list, list[int]]] = {}
        self._abscissa: dict[str, np.ndarray] = {}

    def add(self, entity: str, kind: Kind, stamp_ns: int, value: Any) -> None:
        """Add one row (``kind`` SCALAR, POINT, BARS or an image); send the entity's when due."""
        entry = self._pending.get(entity)
        if entry is not None and isinstance(value, np.ndarray) and \
                value.dtype != entry[2][0].dtype:
            self.send(entity)  # one dtype per tensor column: the rows so far go first
            entry = None
        if entry is None:
            entry = self._pending[entity] = (kind, [], [], [0])
        entry[1].append(stamp_ns)
        entry[2].append(value)
        entry[3][0] += value.size if isinstance(value, np.ndarray) else 1
        if len(entry[1]) >= self.rows or entry[3][0] >= MAX_VALUES:
            self.send(entity)

    def add_bars(self, entity: str, stamp_ns: int, values: np.ndarray,
                 abscissa: np.ndarray) -> None:
        """Add one BarChart row; its ``abscissa`` goes with it when new for the entity."""
        last = self._abscissa.get(entity)
        if last is not None and np.array_equal(last, abscissa):
            self.add(entity, BARS, stamp_ns, values)
            return
        self._abscissa[entity] = abscissa
        self.rec.send_columns(entity, indexes=[time_column([stamp_ns])], columns=[
            *BARS([values]),
            rr.ComponentColumn(rr.BarChart.descriptor_abscissa(), tensor_batch([abscissa]))])

    def send(self, entity: str) -> None:
        """Send the pending rows of ``entity`` with one send_columns call."""
        kind, stamps, values, _ = self._pending.pop(entity)
        self.rec.send_columns(entity, indexes=[time_column(stamps)],
                              columns=kind(values))

    def flush(self) -> None:
        """Send every pending row."""
        for entity in list(self._pending):
            self.send(entity)
