"""
Record <-> message codecs of the model/* topics: critical speeds, Campbell diagram, modes.

The contract (typed rotor_monitor_msgs messages, and the legacy
Float64MultiArray tables of older recordings with their CRITICAL_SPEED_COLUMNS /
CAMPBELL_COLUMNS) is written in :mod:`rotor_monitor.ros.messages`. The
``encode_*_typed`` codecs write the typed messages the model node publishes,
the others the legacy tables (tests, old tools, the offline replay without
ROS); every decoder reads both and raises MessageFormatError naming the topic
and field. family / whirl travel as indices into rotor_model.results
FAMILIES / WHIRLS.
"""
from __future__ import annotations

import array
from collections.abc import Iterable, Sequence
import math

import numpy as np
from rotor_model.results import (
    CampbellResult,
    CriticalSpeed,
    FAMILIES,
    InstabilityOnset,
    TrackedMode,
    WHIRLS,
)
from rotor_monitor.records import ModesAtSpeed, Prediction
from rotor_monitor.ros.encoding import (
    code_of,
    family_of,
    finite,
    ros_classes,
    RosMessage,
    set_stamp,
    split_meta,
    typed_class,
    whirl_of,
)
from rotor_monitor.ros.messages import (
    CAMPBELL_COLUMNS,
    CRITICAL_SPEED_COLUMNS,
    MessageFormatError,
    TOPIC_CAMPBELL,
    TOPIC_CRITICAL_SPEEDS,
    TOPIC_MODES,
)

__all__ = [
    'encode_critical_speeds', 'encode_critical_speeds_typed', 'decode_critical_speeds',
    'encode_campbell', 'encode_campbell_typed', 'decode_campbell', 'encode_prediction',
    'encode_prediction_typed', 'decode_prediction', 'encode_modes', 'encode_modes_typed',
    'decode_modes',
]


# -- legacy tables (std_msgs/Float64MultiArray) -----------------------------------------------

def _table_msg(row_label: str, columns: Sequence[str], table: object) -> RosMessage:
    """Return a (rows, len(columns)) array as a labelled Float64MultiArray."""
    table = np.asarray(table, dtype=np.float64).reshape(-1, len(columns))
    n_rows, n_cols = table.shape
    ros = ros_classes()
    layout = ros.MultiArrayLayout(dim=[
        ros.MultiArrayDimension(label=row_label, size=n_rows, stride=n_rows * n_cols),
        ros.MultiArrayDimension(label=','.join(columns), size=n_cols, stride=n_cols)],
        data_offset=0)
    return ros.Float64MultiArray(layout=layout, data=array.array('d', table.tobytes()))


def _table(msg: RosMessage, topic: str, row_kind: str,
           columns: Sequence[str]) -> tuple[np.ndarray, dict[str, str]]:
    """Return (table (rows, n_cols) float64, metadata dict) of a labelled Float64MultiArray."""
    dims = list(msg.layout.dim)
    if len(dims) != 2:
        raise MessageFormatError(f'{topic}: layout.dim has {len(dims)} entries, expected 2')
    head, meta = split_meta(str(dims[0].label))
    if head != row_kind:
        raise MessageFormatError(
            f'{topic}: layout.dim[0].label row kind {head!r}, expected {row_kind!r}')
    names = tuple(str(dims[1].label).split(','))
    if names != tuple(columns):
        raise MessageFormatError(
            f'{topic}: layout.dim[1].label columns {names}, expected {tuple(columns)}')
    n_rows, n_cols = int(dims[0].size), int(dims[1].size)
    data = np.asarray(msg.data, dtype=np.float64)
    offset = int(msg.layout.data_offset)
    if n_cols != len(columns) or data.size < offset + n_rows * n_cols:
        raise MessageFormatError(
            f'{topic}: data has {data.size} values, layout needs {offset} + {n_rows}x{n_cols}')
    return data[offset:offset + n_rows * n_cols].reshape(n_rows, n_cols), meta


def _indices(values: np.ndarray, topic: str, what: str) -> np.ndarray:
    """Return a column of mode indices (n,) as int; raise naming it if one is not finite."""
    values = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(values) | (np.abs(values) > 2 ** 31)
    if bad.any():
        raise MessageFormatError(f'{topic}: {what} {float(values[bad][0])!r} in row '
                                 f'{int(np.flatnonzero(bad)[0])}, must be a finite integer')
    return np.round(values).astype(int)


def _finite_columns(table: np.ndarray, columns: Sequence[str], names: Sequence[str],
                    topic: str) -> None:
    """Raise naming the row and column if a ``names`` column of ``table`` is NaN/inf."""
    for name in names:
        column = table[:, columns.index(name)]
        bad = np.flatnonzero(~np.isfinite(column))
        if bad.size:
            raise MessageFormatError(f'{topic}: {name}={float(column[bad[0]])!r} in row '
                                     f'{int(bad[0])}, must be a finite number')


def _floats(text: str, topic: str, key: str) -> list[float]:
    """Parse a comma-separated list of floats from label metadata."""
    try:
        return [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise MessageFormatError(f'{topic}: layout.dim[0].label {key}={text!r} '
                                 'is not a comma-separated list of numbers') from None


def encode_critical_speeds(critical_speeds: Iterable[CriticalSpeed]) -> RosMessage:
    """Return a list of CriticalSpeed as the legacy model/critical_speeds table."""
    rows = [[cs.rpm, cs.order, cs.mode_index, cs.frequency_hz,
             code_of(FAMILIES, cs.family, 'family'), code_of(WHIRLS, cs.whirl, 'whirl'),
             cs.damping_ratio, cs.amplification_factor, cs.required_margin_pct,
             cs.actual_margin_pct] for cs in critical_speeds]
    return _table_msg('critical_speed', CRITICAL_SPEED_COLUMNS, rows)


def encode_campbell(campbell: CampbellResult, rig: str = '') -> RosMessage:
    """Return a CampbellResult as the legacy model/campbell long-format table."""
    speeds = np.asarray(campbell.speeds_rpm, dtype=np.float64)
    blocks = [np.column_stack([
        speeds, np.full_like(speeds, m.index),
        np.full_like(speeds, code_of(FAMILIES, m.family, 'family')),
        np.full_like(speeds, code_of(WHIRLS, m.whirl, 'whirl')),
        np.asarray(m.frequency_hz, dtype=np.float64),
        np.asarray(m.damping_ratio, dtype=np.float64)]) for m in campbell.modes]
    table = np.vstack(blocks) if blocks else np.zeros((0, len(CAMPBELL_COLUMNS)))
    lo, hi = campbell.operating_range_rpm
    label = ('campbell_point;orders=' + ','.join(repr(float(o)) for o in campbell.orders)
             + f';operating_range_rpm={float(lo)!r},{float(hi)!r};rig={rig}')
    return _table_msg(label, CAMPBELL_COLUMNS, table)


def encode_prediction(prediction: Prediction) -> tuple[RosMessage, RosMessage]:
    """Return the legacy (critical_speeds table, campbell table) of a Prediction."""
    return (encode_critical_speeds(prediction.critical_speeds),
            encode_campbell(prediction.campbell, prediction.rig))


def encode_modes(modes: ModesAtSpeed) -> RosMessage:
    """Return a ModesAtSpeed as the legacy model/modes table."""
    n = len(modes.mode_index)
    table = np.column_stack([
        np.full(n, modes.speed_rpm, dtype=np.float64), np.asarray(modes.mode_index, float),
        [code_of(FAMILIES, f, 'family') for f in modes.family],
        [code_of(WHIRLS, w, 'whirl') for w in modes.whirl],
        np.asarray(modes.frequency_hz, float), np.asarray(modes.damping_ratio, float),
    ]) if n else np.zeros((0, len(CAMPBELL_COLUMNS)))
    return _table_msg('mode', CAMPBELL_COLUMNS, table)


def _critical_speeds_of_table(msg: RosMessage, topic: str) -> list[CriticalSpeed]:
    """Return the CriticalSpeed records of a legacy model/critical_speeds table."""
    table, _ = _table(msg, topic, 'critical_speed', CRITICAL_SPEED_COLUMNS)
    # An empty table is a valid prediction: no critical speed in range.
    _finite_columns(table, CRITICAL_SPEED_COLUMNS, ('rpm', 'order', 'frequency_hz'), topic)
    index = _indices(table[:, 2], topic, 'mode_index')
    return [CriticalSpeed(
        rpm=float(r[0]), order=float(r[1]), mode_index=int(i),
        frequency_hz=float(r[3]), family=family_of(r[4], topic, 'family'),
        whirl=whirl_of(r[5], topic, 'whirl'), damping_ratio=float(r[6]),
        amplification_factor=float(r[7]), required_margin_pct=float(r[8]),
        actual_margin_pct=float(r[9])) for r, i in zip(table, index)]


def _campbell_of_table(msg: RosMessage, topic: str) -> tuple[CampbellResult, str]:
    """Return (CampbellResult without critical speeds, rig) of a legacy model/campbell table."""
    table, meta = _table(msg, topic, 'campbell_point', CAMPBELL_COLUMNS)
    orders = _floats(meta.get('orders', ''), topic, 'orders')
    op_range = _floats(meta.get('operating_range_rpm', 'nan,nan'), topic, 'operating_range_rpm')
    if len(op_range) != 2:
        raise MessageFormatError(f'{topic}: operating_range_rpm needs 2 values, got {op_range}')
    modes, speeds = [], np.zeros(0)
    if table.size:
        _finite_columns(table, CAMPBELL_COLUMNS, ('speed_rpm',), topic)
        index = _indices(table[:, 1], topic, 'mode_index')
        starts = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])
        lengths = np.diff(np.r_[starts, index.size])
        if np.any(lengths != lengths[0]):
            raise MessageFormatError(
                f'{topic}: modes have different numbers of speeds {lengths.tolist()}')
        speeds = table[:lengths[0], 0].copy()
        for s in starts:
            rows = table[s:s + lengths[0]]
            if not np.array_equal(rows[:, 0], speeds):
                raise MessageFormatError(f'{topic}: mode {index[s]} uses other speeds than mode '
                                         f'{index[0]}; every mode needs the same speed grid')
            modes.append(TrackedMode(
                index=int(index[s]), family=family_of(rows[0, 2], topic, 'family'),
                whirl=whirl_of(rows[0, 3], topic, 'whirl'),
                frequency_hz=rows[:, 4].copy(), damping_ratio=rows[:, 5].copy()))
    campbell = CampbellResult(speeds_rpm=speeds, modes=modes, orders=orders,
                              critical_speeds=[], operating_range_rpm=(op_range[0], op_range[1]))
    return campbell, meta.get('rig', '')


def _modes_of_table(msg: RosMessage, topic: str) -> ModesAtSpeed:
    """Return the ModesAtSpeed of a legacy model/modes table (NaN speed: no modes)."""
    table, _ = _table(msg, topic, 'mode', CAMPBELL_COLUMNS)
    return ModesAtSpeed(
        speed_rpm=float(table[0, 0]) if len(table) else math.nan,
        mode_index=_indices(table[:, 1], topic, 'mode_index'), frequency_hz=table[:, 4].copy(),
        damping_ratio=table[:, 5].copy(),
        family=tuple(family_of(c, topic, 'family') for c in table[:, 2]),
        whirl=tuple(whirl_of(c, topic, 'whirl') for c in table[:, 3]))


# -- typed messages (rotor_monitor_msgs) ------------------------------------------------------

def _onsets_typed(onsets: Iterable[InstabilityOnset]) -> list[RosMessage]:
    """Return InstabilityOnset records as rotor_monitor_msgs/InstabilityOnset messages."""
    cls = typed_class('InstabilityOnset')
    return [cls(rpm=float(o.rpm), from_start=bool(o.from_start), mode_index=int(o.mode_index),
                family=code_of(FAMILIES, o.family, 'family'),
                whirl=code_of(WHIRLS, o.whirl, 'whirl'), frequency_hz=float(o.frequency_hz),
                min_damping_ratio=float(o.min_damping_ratio),
                min_damping_rpm=float(o.min_damping_rpm), mechanism=str(o.mechanism))
            for o in onsets]


def _decode_onsets(onsets: Iterable[RosMessage], topic: str) -> list[InstabilityOnset]:
    """Return the InstabilityOnset records of typed onset messages."""
    return [InstabilityOnset(
        rpm=finite(o.rpm, topic, f'instability_onsets[{i}].rpm'),
        mode_index=int(o.mode_index),
        family=family_of(int(o.family), topic, f'instability_onsets[{i}].family'),
        whirl=whirl_of(int(o.whirl), topic, f'instability_onsets[{i}].whirl'),
        frequency_hz=float(o.frequency_hz), min_damping_ratio=float(o.min_damping_ratio),
        min_damping_rpm=float(o.min_damping_rpm), mechanism=str(o.mechanism),
        from_start=bool(o.from_start)) for i, o in enumerate(onsets)]


def encode_critical_speeds_typed(prediction: Prediction, stamp_ns: int = 0) -> RosMessage:
    """
    Return a Prediction's critical speeds as a rotor_monitor_msgs/CriticalSpeedArray.

    Carries the rig, config hash, operating range, orders and instability
    onsets of ``prediction.campbell``; ``stable`` is False where the mode's
    damping ratio at the crossing is negative. ``stamp_ns`` the computation time.
    """
    campbell = prediction.campbell
    cls = typed_class('CriticalSpeed')
    lo, hi = campbell.operating_range_rpm
    return set_stamp(typed_class('CriticalSpeedArray')(
        rig=str(prediction.rig), config_sha256=str(prediction.config_sha256),
        operating_min_rpm=float(lo), operating_max_rpm=float(hi),
        orders=[float(o) for o in campbell.orders],
        critical_speeds=[cls(
            rpm=float(cs.rpm), order=float(cs.order), mode_index=int(cs.mode_index),
            frequency_hz=float(cs.frequency_hz), family=code_of(FAMILIES, cs.family, 'family'),
            whirl=code_of(WHIRLS, cs.whirl, 'whirl'), damping_ratio=float(cs.damping_ratio),
            amplification_factor=float(cs.amplification_factor),
            required_margin_pct=float(cs.required_margin_pct),
            actual_margin_pct=float(cs.actual_margin_pct),
            stable=not float(cs.damping_ratio) < 0.0) for cs in prediction.critical_speeds],
        instability_onsets=_onsets_typed(campbell.instability_onsets)), stamp_ns)


def _decode_critical_speeds_typed(msg: RosMessage, topic: str) -> list[CriticalSpeed]:
    """Return the CriticalSpeed records of a CriticalSpeedArray."""
    out = []
    for i, cs in enumerate(msg.critical_speeds):
        where = f'critical_speeds[{i}]'
        out.append(CriticalSpeed(
            rpm=finite(cs.rpm, topic, f'{where}.rpm'),
            order=finite(cs.order, topic, f'{where}.order'), mode_index=int(cs.mode_index),
            frequency_hz=finite(cs.frequency_hz, topic, f'{where}.frequency_hz'),
            family=family_of(int(cs.family), topic, f'{where}.family'),
            whirl=whirl_of(int(cs.whirl), topic, f'{where}.whirl'),
            damping_ratio=float(cs.damping_ratio),
            amplification_factor=float(cs.amplification_factor),
            required_margin_pct=float(cs.required_margin_pct),
            actual_margin_pct=float(cs.actual_margin_pct)))
    return out


def _doubles(values: object) -> array.array:
    """Return a float64 sequence (n,) as the array.array('d') a float64[] field takes."""
    return array.array('d', np.asarray(values, np.float64).tobytes())


def encode_campbell_typed(prediction: Prediction, stamp_ns: int = 0) -> RosMessage:
    """Return a Prediction's Campbell diagram as a rotor_monitor_msgs/CampbellDiagram."""
    campbell = prediction.campbell
    cls = typed_class('TrackedMode')
    lo, hi = campbell.operating_range_rpm
    return set_stamp(typed_class('CampbellDiagram')(
        rig=str(prediction.rig), config_sha256=str(prediction.config_sha256),
        speeds_rpm=_doubles(campbell.speeds_rpm),
        modes=[cls(mode_index=int(m.index), family=code_of(FAMILIES, m.family, 'family'),
                   whirl=code_of(WHIRLS, m.whirl, 'whirl'),
                   frequency_hz=_doubles(m.frequency_hz),
                   damping_ratio=_doubles(m.damping_ratio))
               for m in campbell.modes],
        orders=[float(o) for o in campbell.orders], operating_min_rpm=float(lo),
        operating_max_rpm=float(hi),
        instability_onsets=_onsets_typed(campbell.instability_onsets)), stamp_ns)


def _decode_campbell_typed(msg: RosMessage, topic: str) -> tuple[CampbellResult, str, str]:
    """Return (CampbellResult without critical speeds, rig, config hash) of a CampbellDiagram."""
    speeds = np.array(msg.speeds_rpm, dtype=np.float64)
    if not np.all(np.isfinite(speeds)):
        raise MessageFormatError(f'{topic}: speeds_rpm has a NaN or infinite speed')
    modes = []
    for i, m in enumerate(msg.modes):
        freq = np.array(m.frequency_hz, dtype=np.float64)
        zeta = np.array(m.damping_ratio, dtype=np.float64)
        if freq.size != speeds.size or zeta.size != speeds.size:
            raise MessageFormatError(
                f'{topic}: modes[{i}] has {freq.size} frequencies and {zeta.size} damping '
                f'ratios for {speeds.size} speeds_rpm; every mode needs one per speed')
        modes.append(TrackedMode(
            index=int(m.mode_index),
            family=family_of(int(m.family), topic, f'modes[{i}].family'),
            whirl=whirl_of(int(m.whirl), topic, f'modes[{i}].whirl'),
            frequency_hz=freq, damping_ratio=zeta))
    campbell = CampbellResult(
        speeds_rpm=speeds, modes=modes, orders=[float(o) for o in msg.orders],
        critical_speeds=[],
        operating_range_rpm=(float(msg.operating_min_rpm), float(msg.operating_max_rpm)),
        instability_onsets=_decode_onsets(msg.instability_onsets, topic))
    return campbell, str(msg.rig), str(msg.config_sha256)


def encode_prediction_typed(prediction: Prediction,
                            stamp_ns: int = 0) -> tuple[RosMessage, RosMessage]:
    """Return (CriticalSpeedArray, CampbellDiagram) of a Prediction, stamped ``stamp_ns``."""
    return (encode_critical_speeds_typed(prediction, stamp_ns),
            encode_campbell_typed(prediction, stamp_ns))


def encode_modes_typed(modes: ModesAtSpeed, stamp_ns: int = 0) -> RosMessage:
    """Return a ModesAtSpeed as a rotor_monitor_msgs/ModeArray (``stamp_ns`` the speed's)."""
    cls = typed_class('Mode')
    return set_stamp(typed_class('ModeArray')(
        speed_rpm=float(modes.speed_rpm),
        modes=[cls(mode_index=int(i), family=code_of(FAMILIES, f, 'family'),
                   whirl=code_of(WHIRLS, w, 'whirl'), frequency_hz=float(hz),
                   damping_ratio=float(z))
               for i, f, w, hz, z in zip(modes.mode_index, modes.family, modes.whirl,
                                         modes.frequency_hz, modes.damping_ratio)]), stamp_ns)


def _decode_modes_typed(msg: RosMessage, topic: str) -> ModesAtSpeed:
    """Return the ModesAtSpeed of a ModeArray."""
    modes = list(msg.modes)
    return ModesAtSpeed(
        speed_rpm=float(msg.speed_rpm),
        mode_index=np.array([int(m.mode_index) for m in modes], int),
        frequency_hz=np.array([float(m.frequency_hz) for m in modes]),
        damping_ratio=np.array([float(m.damping_ratio) for m in modes]),
        family=tuple(family_of(int(m.family), topic, f'modes[{i}].family')
                     for i, m in enumerate(modes)),
        whirl=tuple(whirl_of(int(m.whirl), topic, f'modes[{i}].whirl')
                    for i, m in enumerate(modes)))


# -- decoders of both formats -----------------------------------------------------------------

def decode_critical_speeds(msg: RosMessage,
                           topic: str = TOPIC_CRITICAL_SPEEDS) -> list[CriticalSpeed]:
    """Return the list of CriticalSpeed of a model/critical_speeds message (typed or legacy)."""
    if hasattr(msg, 'critical_speeds'):
        return _decode_critical_speeds_typed(msg, topic)
    return _critical_speeds_of_table(msg, topic)


def decode_campbell(msg: RosMessage, topic: str = TOPIC_CAMPBELL) -> tuple[CampbellResult, str]:
    """
    Return (CampbellResult without critical speeds, rig name) of a model/campbell message.

    Typed (CampbellDiagram, with instability onsets) or legacy (table).
    """
    if hasattr(msg, 'speeds_rpm'):
        campbell, rig, _ = _decode_campbell_typed(msg, topic)
        return campbell, rig
    return _campbell_of_table(msg, topic)


def decode_prediction(critical_speeds_msg: RosMessage, campbell_msg: RosMessage) -> Prediction:
    """
    Rebuild a Prediction from the model/critical_speeds and model/campbell messages.

    Typed or legacy, in any mix; the config hash comes from a typed
    CampbellDiagram ('' from a legacy table).
    """
    critical_speeds = decode_critical_speeds(critical_speeds_msg)
    if hasattr(campbell_msg, 'speeds_rpm'):
        campbell, rig, config_sha256 = _decode_campbell_typed(campbell_msg, TOPIC_CAMPBELL)
    else:
        (campbell, rig), config_sha256 = _campbell_of_table(campbell_msg, TOPIC_CAMPBELL), ''
    campbell.critical_speeds = critical_speeds
    return Prediction(critical_speeds=critical_speeds, campbell=campbell, rig=rig,
                      config_sha256=config_sha256)


def decode_modes(msg: RosMessage, topic: str = TOPIC_MODES) -> ModesAtSpeed:
    """Return the ModesAtSpeed of a model/modes message, typed or legacy (NaN speed: no modes)."""
    if hasattr(msg, 'speed_rpm'):
        return _decode_modes_typed(msg, topic)
    return _modes_of_table(msg, topic)
