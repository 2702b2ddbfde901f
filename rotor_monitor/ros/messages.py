"""
Topic contract of rotor_monitor: names, types, QoS and the record <-> message codecs.

The nodes publish the typed messages of the rotor_monitor_msgs interface
package (``rotor_monitor_msgs/msg/*.msg``: fields, units and constants are
documented there) for vibration and predictions, and common_interfaces types
for speed, alarms and diagnostics, so generic tools (ros2 topic echo,
rosbag, PlotJuggler, rqt_runtime_monitor) read every topic. Topic names are
relative: run the suite in a namespace (``/cell3``) per test cell.
TOPIC_TYPES maps each topic to its type; LEGACY_TYPES holds the formats of
recordings made before the typed messages (PointCloud2 blocks and
Float64MultiArray tables, described below), which every decoder still reads.

Typed (published):

``vibration`` - rotor_monitor_msgs/VibrationBlock: ``header.stamp`` the
first sample, ``header.frame_id`` the rig frame, ``sample_rate_hz``,
``channels``, ``units`` ('m/s^2' published; 'g' read too), ``sensor_frames``,
``n_samples`` and row-major ``samples`` (n_samples, n_channels) float32,
``sequence`` +1 per block of the publisher.

``model/critical_speeds`` - rotor_monitor_msgs/CriticalSpeedArray (rig,
config_sha256, operating range, orders, CriticalSpeed[] with ``stable``,
InstabilityOnset[]); ``model/campbell`` - rotor_monitor_msgs/CampbellDiagram
(speed grid, TrackedMode[], orders, operating range, InstabilityOnset[]);
``model/modes`` - rotor_monitor_msgs/ModeArray (Mode[] at ``speed_rpm``).
family / whirl are the CriticalSpeed FAMILY_* / WHIRL_* constants, equal to
the indices into rotor_model.results FAMILIES / WHIRLS.

``speed`` - sensor_msgs/JointState (it fits: no own type). One entry per
shaft: ``name`` shaft name, ``velocity`` rad/s, ``position`` shaft angle in
rad (NaN for a shaft without an angle sensor; empty when no shaft has one),
``effort`` empty.

Legacy (read from older recordings; the ``encode_*`` codecs without
``typed`` in their name still write them, for tests and old tools):

``vibration`` (legacy) - sensor_msgs/PointCloud2 used as a sample block:
``header.stamp`` time of the FIRST sample; ``height`` 1, ``width`` number of
samples; one PointField per channel (``name`` channel name, ``datatype``
FLOAT32, ``count`` 1, ``offset`` 4*i); ``point_step`` 4*n_channels,
``row_step`` = ``width * point_step``, little endian, ``is_dense`` True.
``data`` is the C-contiguous float32 array (n_samples, n_channels) in m/s^2,
so ``np.frombuffer(msg.data, '<f4').reshape(width, n_channels)`` reads it
without per-element copies. The sample rate rides in ``header.frame_id`` as
``'<frame>;sample_rate_hz=<float>'`` (e.g. ``'rig;sample_rate_hz=25600.0'``).

``model/critical_speeds``, ``model/campbell``, ``model/modes`` (legacy) -
std_msgs/Float64MultiArray holding one table: ``layout.dim[0]`` rows
(``label`` row kind, optionally followed by ``;key=value`` metadata),
``layout.dim[1]`` columns (``label`` comma-separated column names), row-major
data, ``data_offset`` 0. Columns:

* critical_speeds, row ``critical_speed``: CRITICAL_SPEED_COLUMNS
  (rpm of the reference shaft, order, mode_index, frequency_hz, family code,
  whirl code, damping_ratio, amplification_factor, required_margin_pct,
  actual_margin_pct).
* campbell, row ``campbell_point``, long format, mode-major (all speeds of
  mode 0, then mode 1 ...): CAMPBELL_COLUMNS (speed_rpm, mode_index, family
  code, whirl code, frequency_hz, damping_ratio); metadata
  ``orders=<o1>,<o2>...;operating_range_rpm=<min>,<max>;rig=<name>``.
* modes (natural frequencies at the current running speed, from the
  Campbell data), row ``mode``: CAMPBELL_COLUMNS.

family / whirl codes are indices into rotor_model.results.FAMILIES
('rigid', 'lateral', 'torsional', 'axial', 'body', 'coupled') and WHIRLS
('forward', 'backward', 'none').

QoS of the model/* topics (typed or legacy) PREDICTION_QOS: TRANSIENT_LOCAL,
RELIABLE, depth 1 (late joiners get the last prediction). ``vibration`` is
RELIABLE both ways (VIBRATION_QOS): a sensor-data (BEST_EFFORT) driver does not
match and is counted on ``/diagnostics`` with the side to change.

``alarms`` - diagnostic_msgs/DiagnosticArray, one status per alarm source
(``name`` the source, e.g. ``critical_speed``, ``vibration_level/de_y``,
``model_drift``, ``sensor_health/de_y``), ``level`` OK/WARN/ERROR/STALE,
``message`` operator text, ``values`` key/values with units in the keys.
Latched (ALARM_QOS) so an operator screen that starts late sees the state.

``vibration/overall`` - diagnostic_msgs/DiagnosticArray, one status per
sensor (``name`` channel name, ``level`` its vibration-level alarm state),
values OVERALL_KEYS as decimal strings: velocity_rms_mm_s,
acceleration_rms_m_s2, amplitude_1x_mm_s (peak), phase_1x_deg, speed_rpm;
``header.stamp`` the centre of the analysis segment (message time).

Decoders accept rclpy messages and rosbags-deserialised messages alike
(rosbags gives numpy arrays and int levels); a malformed message raises
MessageFormatError naming the topic and field.
"""
import array
import functools
import importlib
import importlib.util
import math
from pathlib import Path
import types

import numpy as np
from rotor_model.errors import RotorModelError
from rotor_model.results import (
    CampbellResult,
    CriticalSpeed,
    FAMILIES,
    InstabilityOnset,
    TrackedMode,
    WHIRLS,
)
from rotor_monitor.ingest.can_codec import ACCELERATION_UNITS
from rotor_monitor.records import (
    AlarmStatus,
    ModesAtSpeed,
    OverallLevel,
    Prediction,
    SpeedSample,
    VibrationBlock,
)
from rotor_monitor.shipped import SOURCE_TREE

__all__ = [
    'AlarmStatus', 'ModesAtSpeed', 'OverallLevel', 'Prediction', 'SpeedSample',
    'VibrationBlock', 'MessageFormatError',
]

TOPIC_SPEED = 'speed'
TOPIC_VIBRATION = 'vibration'
TOPIC_CRITICAL_SPEEDS = 'model/critical_speeds'
TOPIC_CAMPBELL = 'model/campbell'
TOPIC_MODES = 'model/modes'
TOPIC_ALARMS = 'alarms'
TOPIC_OVERALL = 'vibration/overall'
TOPIC_DIAGNOSTICS = '/diagnostics'

MSGS_PACKAGE = 'rotor_monitor_msgs'
# The type each node publishes on each topic (ROS 2 names, as in bags and rosbags).
TOPIC_TYPES = {
    TOPIC_SPEED: 'sensor_msgs/msg/JointState',
    TOPIC_VIBRATION: f'{MSGS_PACKAGE}/msg/VibrationBlock',
    TOPIC_CRITICAL_SPEEDS: f'{MSGS_PACKAGE}/msg/CriticalSpeedArray',
    TOPIC_CAMPBELL: f'{MSGS_PACKAGE}/msg/CampbellDiagram',
    TOPIC_MODES: f'{MSGS_PACKAGE}/msg/ModeArray',
    TOPIC_ALARMS: 'diagnostic_msgs/msg/DiagnosticArray',
    TOPIC_OVERALL: 'diagnostic_msgs/msg/DiagnosticArray',
    TOPIC_DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}
# The types of the same topics in recordings made before rotor_monitor_msgs (still read).
LEGACY_TYPES = {
    TOPIC_VIBRATION: 'sensor_msgs/msg/PointCloud2',
    TOPIC_CRITICAL_SPEEDS: 'std_msgs/msg/Float64MultiArray',
    TOPIC_CAMPBELL: 'std_msgs/msg/Float64MultiArray',
    TOPIC_MODES: 'std_msgs/msg/Float64MultiArray',
}


def msg_class(msgtype: str) -> type:
    """Return the rclpy class of a ROS 2 type name, e.g. TOPIC_TYPES[TOPIC_VIBRATION]."""
    package, _, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except ImportError as exc:
        what = ('build the interface package with `make msgs` (or colcon, see '
                'docs/ros-interfaces.md)' if package == MSGS_PACKAGE else 'install it')
        raise ImportError(f'{msgtype}: message package {package!r} not importable ({exc}); '
                          f'{what}') from None


def topic_class(topic: str) -> type:
    """Return the rclpy class rotor_monitor publishes on ``topic`` (a TOPIC_* name)."""
    return msg_class(TOPIC_TYPES[topic])


def msg_definitions() -> dict:
    """
    Return {ROS 2 type name: .msg text} of every rotor_monitor_msgs message.

    From the installed package's share folder (``<prefix>/share``, beside its
    ``<prefix>/lib/python3.X/site-packages``: the venv or a colcon install),
    else from the source tree beside this package (the offline replay without
    the built package); bag writers store these definitions and rosbags
    typestores register them (see :func:`register_msgs`).
    """
    folders = [SOURCE_TREE / MSGS_PACKAGE / 'msg']
    try:  # where the package is installed, without importing it (no ROS needed)
        spec = importlib.util.find_spec(MSGS_PACKAGE)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        prefix = Path(spec.origin).resolve().parents[4]
        folders.insert(0, prefix / 'share' / MSGS_PACKAGE / 'msg')
    for folder in folders:
        files = sorted(folder.glob('*.msg'))
        if files:
            return {f'{MSGS_PACKAGE}/msg/{f.stem}': f.read_text() for f in files}
    raise FileNotFoundError(f'{MSGS_PACKAGE}: no msg/*.msg in {[str(f) for f in folders]}; '
                            'build it with `make msgs`')


def register_msgs(typestore) -> object:
    """Register the rotor_monitor_msgs types in a rosbags ``typestore``; return it."""
    from rosbags.typesys import get_types_from_msg
    missing = {name: text for name, text in msg_definitions().items()
               if name not in typestore.fielddefs}
    types_ = {}
    for name, text in missing.items():
        types_.update(get_types_from_msg(text, name))
    typestore.register(types_)
    return typestore


# sensor_msgs/PointField.FLOAT32: decoding needs the constant, not the ROS package.
POINT_FIELD_FLOAT32 = 7


@functools.cache
def _ros() -> types.SimpleNamespace:
    """
    Return the message classes the encoders build: rclpy's, imported on first encode.

    Without ROS (the offline replay) they are rosbags' typestore classes of the
    same types, which the decoders read alike; the offline path only encodes the
    model/* tables (``_table_msg``, keyword construction works for both).
    """
    names = {'Time': 'builtin_interfaces/msg/Time',
             'DiagnosticArray': 'diagnostic_msgs/msg/DiagnosticArray',
             'DiagnosticStatus': 'diagnostic_msgs/msg/DiagnosticStatus',
             'KeyValue': 'diagnostic_msgs/msg/KeyValue',
             'JointState': 'sensor_msgs/msg/JointState',
             'PointCloud2': 'sensor_msgs/msg/PointCloud2',
             'PointField': 'sensor_msgs/msg/PointField',
             'Float64MultiArray': 'std_msgs/msg/Float64MultiArray',
             'MultiArrayLayout': 'std_msgs/msg/MultiArrayLayout',
             'MultiArrayDimension': 'std_msgs/msg/MultiArrayDimension'}
    try:
        classes = {}
        for name, full in names.items():
            package, _, _ = full.split('/')
            classes[name] = getattr(importlib.import_module(f'{package}.msg'), name)
    except ImportError:
        from rosbags.typesys import get_typestore, Stores
        store = get_typestore(Stores.LATEST)
        classes = {name: store.types[full] for name, full in names.items()}
    return types.SimpleNamespace(**classes)


@functools.cache
def _qos_profiles() -> dict:
    """Return the topic QoS profiles by name (rclpy is imported on first use)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    def profile(depth, durability):
        return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE, durability=durability)
    prediction = profile(1, DurabilityPolicy.TRANSIENT_LOCAL)
    return {
        'PREDICTION_QOS': prediction,
        'ALARM_QOS': prediction,
        # Reliable with a deep queue, published and subscribed: a dropped vibration block is
        # a gap in the spectra (a best-effort subscription would match sensor-data drivers
        # too, but loses blocks on a loaded host); a BEST_EFFORT driver is reported on
        # /diagnostics (diagnostics.QosEventCounter) with the side to change.
        'VIBRATION_QOS': profile(100, DurabilityPolicy.VOLATILE),
        'SPEED_QOS': profile(50, DurabilityPolicy.VOLATILE),
        'OVERALL_QOS': profile(10, DurabilityPolicy.VOLATILE),
    }


def __getattr__(name: str):
    """Resolve the ``*_QOS`` profiles lazily (PEP 562), so importing needs no rclpy."""
    if name.endswith('_QOS') and name in _qos_profiles():
        return _qos_profiles()[name]
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


SAMPLE_RATE_KEY = 'sample_rate_hz'
# Highest accelerometer sample rate a vibration block may claim, Hz: above it the
# segment and hold times round to nothing (a bogus frame_id, not a DAQ).
MAX_SAMPLE_RATE_HZ = 1e7
CRITICAL_SPEED_COLUMNS = (
    'rpm', 'order', 'mode_index', 'frequency_hz', 'family', 'whirl', 'damping_ratio',
    'amplification_factor', 'required_margin_pct', 'actual_margin_pct')
CAMPBELL_COLUMNS = (
    'speed_rpm', 'mode_index', 'family', 'whirl', 'frequency_hz', 'damping_ratio')
OVERALL_KEYS = (
    'velocity_rms_mm_s', 'acceleration_rms_m_s2', 'amplitude_1x_mm_s', 'phase_1x_deg',
    'speed_rpm')


class MessageFormatError(RotorModelError):
    """A message does not follow the rotor_monitor topic contract (names topic and field)."""


def stamp_to_ns(stamp):
    """Return a builtin_interfaces/Time (rclpy or rosbags) as integer ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(stamp_ns):
    """Return integer ns as a builtin_interfaces/Time."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return _ros().Time(sec=sec, nanosec=nanosec)


def _split_meta(text):
    """Split ``'head;k=v;k2=v2'`` into ('head', {'k': 'v', 'k2': 'v2'})."""
    head, *items = text.split(';')
    meta = {}
    for item in items:
        key, sep, value = item.partition('=')
        if sep:
            meta[key.strip()] = value.strip()
    return head, meta


def _level_int(level):
    """DiagnosticStatus.level as int (bytes in rclpy, int in rosbags)."""
    if isinstance(level, (bytes, bytearray)):
        if len(level) != 1:
            raise MessageFormatError(f'level={bytes(level)!r}, must be one byte 0..3')
        return level[0]
    return int(level)


def _bytes_view(values, dtype):
    """Copy a C-contiguous numpy array into an array.array('B') in one memcpy."""
    buf = array.array('B')
    buf.frombytes(np.ascontiguousarray(values, dtype=dtype).data.cast('B'))
    return buf


def _block_samples(block):
    """Return a VibrationBlock's samples (n_samples, n_channels); raise if shape or rate is bad."""
    samples = np.asarray(block.samples)
    if samples.ndim != 2 or samples.shape[1] != len(block.channels):
        raise MessageFormatError(
            f'vibration: samples shape {samples.shape} does not match '
            f'{len(block.channels)} channels {tuple(block.channels)}')
    if not 0 < block.sample_rate_hz <= MAX_SAMPLE_RATE_HZ:
        raise MessageFormatError(
            f'vibration: sample_rate_hz={block.sample_rate_hz!r}, allowed (0, '
            f'{MAX_SAMPLE_RATE_HZ:g}] Hz')
    return samples


def encode_vibration(block):
    """
    Return a VibrationBlock as a sensor_msgs/PointCloud2 (see module docstring).

    ``block.samples`` (n_samples, n_channels) is written as little-endian
    float32 with one memory copy.
    """
    samples = _block_samples(block)
    n_samples, n_channels = samples.shape
    ros = _ros()
    msg = ros.PointCloud2()
    msg.header.stamp = ns_to_stamp(block.stamp_ns)
    msg.header.frame_id = f'{block.frame_id};{SAMPLE_RATE_KEY}={float(block.sample_rate_hz)!r}'
    msg.height = 1
    msg.width = n_samples
    msg.fields = [ros.PointField(name=str(name), offset=4 * i, datatype=POINT_FIELD_FLOAT32,
                                 count=1)
                  for i, name in enumerate(block.channels)]
    msg.is_bigendian = False
    msg.point_step = 4 * n_channels
    msg.row_step = msg.point_step * n_samples
    msg.data = _bytes_view(samples, '<f4')
    msg.is_dense = True
    return msg


def decode_vibration(msg, topic=TOPIC_VIBRATION):
    """
    Return a VibrationBlock from a typed VibrationBlock or a legacy PointCloud2.

    Either as an rclpy or a rosbags message. ``samples`` (n_samples,
    n_channels) float32 m/s^2 is a zero-copy view of the message buffer
    (converted when a typed block's units are 'g'). Raises MessageFormatError
    naming ``topic`` and the field.
    """
    if hasattr(msg, 'sample_rate_hz'):
        return _decode_vibration_typed(msg, topic)
    frame_id, meta = _split_meta(str(msg.header.frame_id))
    try:
        sample_rate_hz = float(meta[SAMPLE_RATE_KEY])
    except (KeyError, ValueError):
        raise MessageFormatError(
            f'{topic}: header.frame_id={msg.header.frame_id!r} lacks '
            f"';{SAMPLE_RATE_KEY}=<Hz>'") from None
    if not 0 < sample_rate_hz <= MAX_SAMPLE_RATE_HZ:
        raise MessageFormatError(
            f'{topic}: header.frame_id {SAMPLE_RATE_KEY}={sample_rate_hz!r}, allowed (0, '
            f'{MAX_SAMPLE_RATE_HZ:g}] Hz')
    fields = list(msg.fields)
    if not fields:
        raise MessageFormatError(f'{topic}: fields is empty, need one FLOAT32 field per channel')
    for i, f in enumerate(fields):
        if int(f.datatype) != POINT_FIELD_FLOAT32 or int(f.offset) != 4 * i or int(f.count) != 1:
            raise MessageFormatError(
                f'{topic}: fields[{i}] ({f.name!r}) datatype={int(f.datatype)} '
                f'offset={int(f.offset)} count={int(f.count)}; expected FLOAT32 (7), '
                f'offset {4 * i}, count 1')
    n_channels = len(fields)
    channels = tuple(str(f.name) for f in fields)
    if len(set(channels)) != n_channels:
        raise MessageFormatError(f'{topic}: fields names {channels} repeat a channel; each '
                                 'channel needs its own name')
    height, width = int(msg.height), int(msg.width)
    if height != 1:
        raise MessageFormatError(f'{topic}: height={height}, must be 1 (samples along width)')
    if width == 0:
        raise MessageFormatError(f'{topic}: width=0, a block needs at least one sample')
    if int(msg.point_step) != 4 * n_channels:
        raise MessageFormatError(
            f'{topic}: point_step={int(msg.point_step)}, must be {4 * n_channels} '
            f'for {n_channels} float32 channels')
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    if raw.size != width * 4 * n_channels:
        raise MessageFormatError(
            f'{topic}: data has {raw.size} bytes, width*point_step is {width * 4 * n_channels}')
    samples = raw.view('>f4' if msg.is_bigendian else '<f4').reshape(width, n_channels)
    if msg.is_bigendian:
        samples = samples.astype(np.float32)
    return VibrationBlock(
        stamp_ns=stamp_to_ns(msg.header.stamp), sample_rate_hz=sample_rate_hz,
        channels=channels, samples=samples, frame_id=frame_id)


def encode_speed(sample):
    """Return a SpeedSample as a sensor_msgs/JointState (velocity rad/s, position rad)."""
    velocity = np.asarray(sample.velocity_rad_s, dtype=np.float64).ravel()
    if velocity.size != len(sample.names):
        raise MessageFormatError(
            f'speed: {velocity.size} velocities for {len(sample.names)} names')
    msg = _ros().JointState()
    msg.header.stamp = ns_to_stamp(sample.stamp_ns)
    msg.name = [str(n) for n in sample.names]
    msg.velocity = array.array('d', velocity.tobytes())
    if sample.position_rad is not None:
        position = np.asarray(sample.position_rad, dtype=np.float64).ravel()
        if position.size != velocity.size:
            raise MessageFormatError(
                f'speed: {position.size} positions for {velocity.size} shafts')
        msg.position = array.array('d', position.tobytes())
    return msg


def decode_speed(msg, topic=TOPIC_SPEED):
    """Return a SpeedSample from a JointState (rclpy or rosbags message)."""
    names = tuple(map(str, msg.name))
    if not names:
        raise MessageFormatError(f'{topic}: name is empty, need one entry per shaft')
    velocity = np.array(msg.velocity, dtype=np.float64)
    if velocity.size != len(names):
        raise MessageFormatError(
            f'{topic}: velocity has {velocity.size} entries for {len(names)} names {names}')
    position = None
    if len(msg.position):
        position = np.array(msg.position, dtype=np.float64)
        if position.size != len(names):
            raise MessageFormatError(
                f'{topic}: position has {position.size} entries, must be 0 or {len(names)}')
    return SpeedSample(stamp_to_ns(msg.header.stamp), names, velocity, position)


def _table_msg(row_label, columns, table):
    """Return a (rows, len(columns)) array as a labelled Float64MultiArray."""
    table = np.asarray(table, dtype=np.float64).reshape(-1, len(columns))
    n_rows, n_cols = table.shape
    ros = _ros()
    layout = ros.MultiArrayLayout(dim=[
        ros.MultiArrayDimension(label=row_label, size=n_rows, stride=n_rows * n_cols),
        ros.MultiArrayDimension(label=','.join(columns), size=n_cols, stride=n_cols)],
        data_offset=0)
    return ros.Float64MultiArray(layout=layout, data=array.array('d', table.tobytes()))


def _table(msg, topic, row_kind, columns):
    """Return (table (rows, n_cols) float64, metadata dict) of a labelled Float64MultiArray."""
    dims = list(msg.layout.dim)
    if len(dims) != 2:
        raise MessageFormatError(f'{topic}: layout.dim has {len(dims)} entries, expected 2')
    head, meta = _split_meta(str(dims[0].label))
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


def _code(names, value, what):
    """Return the index of ``value`` in the categorical tuple ``names``."""
    if value not in names:
        raise MessageFormatError(f'{what}={value!r}, allowed {names}')
    return names.index(value)


def _name(names, code, topic, what):
    """Return the categorical name for integer ``code`` (inverse of _code)."""
    if not -0.5 < code < len(names) - 0.5:  # also False for NaN
        raise MessageFormatError(
            f'{topic}: {what} code {float(code)!r}, allowed 0..{len(names) - 1}')
    return names[int(round(code))]


def _indices(values, topic, what):
    """Return a column of mode indices (n,) as int; raise naming it if one is not finite."""
    values = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(values) | (np.abs(values) > 2 ** 31)
    if bad.any():
        raise MessageFormatError(f'{topic}: {what} {float(values[bad][0])!r} in row '
                                 f'{int(np.flatnonzero(bad)[0])}, must be a finite integer')
    return np.round(values).astype(int)


def _finite_columns(table, columns, names, topic):
    """Raise naming the row and column if a ``names`` column of ``table`` is NaN/inf."""
    for name in names:
        column = table[:, columns.index(name)]
        bad = np.flatnonzero(~np.isfinite(column))
        if bad.size:
            raise MessageFormatError(f'{topic}: {name}={float(column[bad[0]])!r} in row '
                                     f'{int(bad[0])}, must be a finite number')


def encode_critical_speeds(critical_speeds):
    """Return a list of CriticalSpeed as the model/critical_speeds table."""
    rows = [[cs.rpm, cs.order, cs.mode_index, cs.frequency_hz,
             _code(FAMILIES, cs.family, 'family'), _code(WHIRLS, cs.whirl, 'whirl'),
             cs.damping_ratio, cs.amplification_factor, cs.required_margin_pct,
             cs.actual_margin_pct] for cs in critical_speeds]
    return _table_msg('critical_speed', CRITICAL_SPEED_COLUMNS, rows)


def decode_critical_speeds(msg, topic=TOPIC_CRITICAL_SPEEDS):
    """Return the list of CriticalSpeed of a model/critical_speeds message (typed or legacy)."""
    if hasattr(msg, 'critical_speeds'):
        return _decode_critical_speeds_typed(msg, topic)
    table, _ = _table(msg, topic, 'critical_speed', CRITICAL_SPEED_COLUMNS)
    # An empty table is a valid prediction: no critical speed in range.
    _finite_columns(table, CRITICAL_SPEED_COLUMNS, ('rpm', 'order', 'frequency_hz'), topic)
    index = _indices(table[:, 2], topic, 'mode_index')
    return [CriticalSpeed(
        rpm=float(r[0]), order=float(r[1]), mode_index=int(i),
        frequency_hz=float(r[3]), family=_name(FAMILIES, r[4], topic, 'family'),
        whirl=_name(WHIRLS, r[5], topic, 'whirl'), damping_ratio=float(r[6]),
        amplification_factor=float(r[7]), required_margin_pct=float(r[8]),
        actual_margin_pct=float(r[9])) for r, i in zip(table, index)]


def encode_campbell(campbell, rig=''):
    """Return a CampbellResult as the model/campbell long-format table (see module doc)."""
    speeds = np.asarray(campbell.speeds_rpm, dtype=np.float64)
    blocks = [np.column_stack([
        speeds, np.full_like(speeds, m.index),
        np.full_like(speeds, _code(FAMILIES, m.family, 'family')),
        np.full_like(speeds, _code(WHIRLS, m.whirl, 'whirl')),
        np.asarray(m.frequency_hz, dtype=np.float64),
        np.asarray(m.damping_ratio, dtype=np.float64)]) for m in campbell.modes]
    table = np.vstack(blocks) if blocks else np.zeros((0, len(CAMPBELL_COLUMNS)))
    lo, hi = campbell.operating_range_rpm
    label = ('campbell_point;orders=' + ','.join(repr(float(o)) for o in campbell.orders)
             + f';operating_range_rpm={float(lo)!r},{float(hi)!r};rig={rig}')
    return _table_msg(label, CAMPBELL_COLUMNS, table)


def _floats(text, topic, key):
    """Parse a comma-separated list of floats from label metadata."""
    try:
        return [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise MessageFormatError(f'{topic}: layout.dim[0].label {key}={text!r} '
                                 'is not a comma-separated list of numbers') from None


def decode_campbell(msg, topic=TOPIC_CAMPBELL):
    """
    Return (CampbellResult without critical speeds, rig name) of a model/campbell message.

    Typed (CampbellDiagram, with instability onsets) or legacy (table).
    """
    if hasattr(msg, 'speeds_rpm'):
        return _decode_campbell_typed(msg, topic)[:2]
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
                index=int(index[s]), family=_name(FAMILIES, rows[0, 2], topic, 'family'),
                whirl=_name(WHIRLS, rows[0, 3], topic, 'whirl'),
                frequency_hz=rows[:, 4].copy(), damping_ratio=rows[:, 5].copy()))
    campbell = CampbellResult(speeds_rpm=speeds, modes=modes, orders=orders,
                              critical_speeds=[], operating_range_rpm=tuple(op_range))
    return campbell, meta.get('rig', '')


def encode_prediction(prediction):
    """Return (critical_speeds msg, campbell msg) of a Prediction."""
    return (encode_critical_speeds(prediction.critical_speeds),
            encode_campbell(prediction.campbell, prediction.rig))


def decode_prediction(critical_speeds_msg, campbell_msg):
    """
    Rebuild a Prediction from the model/critical_speeds and model/campbell messages.

    Typed or legacy, in any mix; the config hash comes from a typed
    CampbellDiagram ('' from a legacy table).
    """
    critical_speeds = decode_critical_speeds(critical_speeds_msg)
    if hasattr(campbell_msg, 'speeds_rpm'):
        campbell, rig, config_sha256 = _decode_campbell_typed(campbell_msg, TOPIC_CAMPBELL)
    else:
        (campbell, rig), config_sha256 = decode_campbell(campbell_msg), ''
    campbell.critical_speeds = critical_speeds
    return Prediction(critical_speeds=critical_speeds, campbell=campbell, rig=rig,
                      config_sha256=config_sha256)


def encode_modes(modes):
    """Return a ModesAtSpeed as the model/modes table."""
    n = len(modes.mode_index)
    table = np.column_stack([
        np.full(n, modes.speed_rpm, dtype=np.float64), np.asarray(modes.mode_index, float),
        [_code(FAMILIES, f, 'family') for f in modes.family],
        [_code(WHIRLS, w, 'whirl') for w in modes.whirl],
        np.asarray(modes.frequency_hz, float), np.asarray(modes.damping_ratio, float),
    ]) if n else np.zeros((0, len(CAMPBELL_COLUMNS)))
    return _table_msg('mode', CAMPBELL_COLUMNS, table)


def decode_modes(msg, topic=TOPIC_MODES):
    """Return the ModesAtSpeed of a model/modes message, typed or legacy (NaN speed: no modes)."""
    if hasattr(msg, 'speed_rpm'):
        return _decode_modes_typed(msg, topic)
    table, _ = _table(msg, topic, 'mode', CAMPBELL_COLUMNS)
    return ModesAtSpeed(
        speed_rpm=float(table[0, 0]) if len(table) else math.nan,
        mode_index=_indices(table[:, 1], topic, 'mode_index'), frequency_hz=table[:, 4].copy(),
        damping_ratio=table[:, 5].copy(),
        family=tuple(_name(FAMILIES, c, topic, 'family') for c in table[:, 2]),
        whirl=tuple(_name(WHIRLS, c, topic, 'whirl') for c in table[:, 3]))


# -- typed messages (rotor_monitor_msgs) ------------------------------------------------------

def _typed(name):
    """Return the rclpy class of rotor_monitor_msgs/msg/``name``."""
    return msg_class(f'{MSGS_PACKAGE}/msg/{name}')


def _unit_factor(unit, topic, i, channel):
    """Return the factor from a VibrationBlock unit string to m/s^2."""
    try:
        return ACCELERATION_UNITS[str(unit).strip()]
    except KeyError:
        raise MessageFormatError(
            f'{topic}: units[{i}] ({channel!r}) {str(unit)!r}, allowed '
            f'{tuple(ACCELERATION_UNITS)}') from None


def encode_vibration_typed(block: VibrationBlock, sequence: int = 0) -> object:
    """
    Return a VibrationBlock record as a rotor_monitor_msgs/VibrationBlock.

    ``block.samples`` (n_samples, n_channels) m/s^2 is written as float32
    row-major with one memory copy; ``sequence`` is the publisher's block counter.
    """
    samples = _block_samples(block)
    cls = _typed('VibrationBlock')
    msg = cls(sample_rate_hz=float(block.sample_rate_hz),
              channels=[str(c) for c in block.channels],
              units=[cls.UNIT_ACCELERATION] * len(block.channels),
              sensor_frames=[''] * len(block.channels),
              n_samples=int(samples.shape[0]), sequence=int(sequence))
    msg.header.stamp = ns_to_stamp(block.stamp_ns)
    msg.header.frame_id = str(block.frame_id)
    buf = array.array('f')
    buf.frombytes(np.ascontiguousarray(samples, dtype=np.float32).data.cast('B'))
    msg.samples = buf
    return msg


def _decode_vibration_typed(msg, topic):
    """Return the VibrationBlock record of a rotor_monitor_msgs/VibrationBlock."""
    rate = float(msg.sample_rate_hz)
    if not 0 < rate <= MAX_SAMPLE_RATE_HZ:
        raise MessageFormatError(
            f'{topic}: sample_rate_hz={rate!r}, allowed (0, {MAX_SAMPLE_RATE_HZ:g}] Hz')
    channels = tuple(str(c) for c in msg.channels)
    n_channels = len(channels)
    if not n_channels:
        raise MessageFormatError(f'{topic}: channels is empty, need one name per channel')
    if len(set(channels)) != n_channels:
        raise MessageFormatError(f'{topic}: channels {channels} repeat a channel; each '
                                 'channel needs its own name')
    units = list(msg.units)
    if len(units) != n_channels:
        raise MessageFormatError(
            f'{topic}: units has {len(units)} entries for {n_channels} channels {channels}')
    n_samples = int(msg.n_samples)
    if n_samples == 0:
        raise MessageFormatError(f'{topic}: n_samples=0, a block needs at least one sample')
    samples = np.asarray(msg.samples, dtype=np.float32)
    if samples.size != n_samples * n_channels:
        raise MessageFormatError(
            f'{topic}: samples has {samples.size} values, n_samples*channels is '
            f'{n_samples * n_channels}')
    samples = samples.reshape(n_samples, n_channels)
    factors = np.array([_unit_factor(u, topic, i, c)
                        for i, (u, c) in enumerate(zip(units, channels))], np.float32)
    if np.any(factors != 1.0):
        samples = samples * factors
    return VibrationBlock(stamp_ns=stamp_to_ns(msg.header.stamp), sample_rate_hz=rate,
                          channels=channels, samples=samples,
                          frame_id=str(msg.header.frame_id))


def _onsets_typed(onsets):
    """Return InstabilityOnset records as rotor_monitor_msgs/InstabilityOnset messages."""
    cls = _typed('InstabilityOnset')
    return [cls(rpm=float(o.rpm), from_start=bool(o.from_start), mode_index=int(o.mode_index),
                family=_code(FAMILIES, o.family, 'family'),
                whirl=_code(WHIRLS, o.whirl, 'whirl'), frequency_hz=float(o.frequency_hz),
                min_damping_ratio=float(o.min_damping_ratio),
                min_damping_rpm=float(o.min_damping_rpm), mechanism=str(o.mechanism))
            for o in onsets]


def _decode_onsets(onsets, topic):
    """Return the InstabilityOnset records of typed onset messages."""
    return [InstabilityOnset(
        rpm=_finite(o.rpm, topic, f'instability_onsets[{i}].rpm'),
        mode_index=int(o.mode_index),
        family=_name(FAMILIES, int(o.family), topic, f'instability_onsets[{i}].family'),
        whirl=_name(WHIRLS, int(o.whirl), topic, f'instability_onsets[{i}].whirl'),
        frequency_hz=float(o.frequency_hz), min_damping_ratio=float(o.min_damping_ratio),
        min_damping_rpm=float(o.min_damping_rpm), mechanism=str(o.mechanism),
        from_start=bool(o.from_start)) for i, o in enumerate(onsets)]


def _finite(value, topic, what):
    """Return ``value`` as float; raise naming ``what`` when it is NaN or infinite."""
    value = float(value)
    if not math.isfinite(value):
        raise MessageFormatError(f'{topic}: {what}={value!r}, must be a finite number')
    return value


def _header(msg, stamp_ns):
    """Set ``msg.header.stamp`` to ``stamp_ns``; return ``msg``."""
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def encode_critical_speeds_typed(prediction: Prediction, stamp_ns: int = 0) -> object:
    """
    Return a Prediction's critical speeds as a rotor_monitor_msgs/CriticalSpeedArray.

    Carries the rig, config hash, operating range, orders and instability
    onsets of ``prediction.campbell``; ``stable`` is False where the mode's
    damping ratio at the crossing is negative. ``stamp_ns`` the computation time.
    """
    campbell = prediction.campbell
    cls = _typed('CriticalSpeed')
    lo, hi = campbell.operating_range_rpm
    return _header(_typed('CriticalSpeedArray')(
        rig=str(prediction.rig), config_sha256=str(prediction.config_sha256),
        operating_min_rpm=float(lo), operating_max_rpm=float(hi),
        orders=[float(o) for o in campbell.orders],
        critical_speeds=[cls(
            rpm=float(cs.rpm), order=float(cs.order), mode_index=int(cs.mode_index),
            frequency_hz=float(cs.frequency_hz), family=_code(FAMILIES, cs.family, 'family'),
            whirl=_code(WHIRLS, cs.whirl, 'whirl'), damping_ratio=float(cs.damping_ratio),
            amplification_factor=float(cs.amplification_factor),
            required_margin_pct=float(cs.required_margin_pct),
            actual_margin_pct=float(cs.actual_margin_pct),
            stable=not float(cs.damping_ratio) < 0.0) for cs in prediction.critical_speeds],
        instability_onsets=_onsets_typed(campbell.instability_onsets)), stamp_ns)


def _decode_critical_speeds_typed(msg, topic):
    """Return the CriticalSpeed records of a CriticalSpeedArray."""
    out = []
    for i, cs in enumerate(msg.critical_speeds):
        where = f'critical_speeds[{i}]'
        out.append(CriticalSpeed(
            rpm=_finite(cs.rpm, topic, f'{where}.rpm'),
            order=_finite(cs.order, topic, f'{where}.order'), mode_index=int(cs.mode_index),
            frequency_hz=_finite(cs.frequency_hz, topic, f'{where}.frequency_hz'),
            family=_name(FAMILIES, int(cs.family), topic, f'{where}.family'),
            whirl=_name(WHIRLS, int(cs.whirl), topic, f'{where}.whirl'),
            damping_ratio=float(cs.damping_ratio),
            amplification_factor=float(cs.amplification_factor),
            required_margin_pct=float(cs.required_margin_pct),
            actual_margin_pct=float(cs.actual_margin_pct)))
    return out


def encode_campbell_typed(prediction: Prediction, stamp_ns: int = 0) -> object:
    """Return a Prediction's Campbell diagram as a rotor_monitor_msgs/CampbellDiagram."""
    campbell = prediction.campbell
    cls = _typed('TrackedMode')
    lo, hi = campbell.operating_range_rpm
    return _header(_typed('CampbellDiagram')(
        rig=str(prediction.rig), config_sha256=str(prediction.config_sha256),
        speeds_rpm=array.array('d', np.asarray(campbell.speeds_rpm, np.float64).tobytes()),
        modes=[cls(mode_index=int(m.index), family=_code(FAMILIES, m.family, 'family'),
                   whirl=_code(WHIRLS, m.whirl, 'whirl'),
                   frequency_hz=array.array('d', np.asarray(m.frequency_hz, np.float64)
                                            .tobytes()),
                   damping_ratio=array.array('d', np.asarray(m.damping_ratio, np.float64)
                                             .tobytes()))
               for m in campbell.modes],
        orders=[float(o) for o in campbell.orders], operating_min_rpm=float(lo),
        operating_max_rpm=float(hi),
        instability_onsets=_onsets_typed(campbell.instability_onsets)), stamp_ns)


def _decode_campbell_typed(msg, topic):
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
            family=_name(FAMILIES, int(m.family), topic, f'modes[{i}].family'),
            whirl=_name(WHIRLS, int(m.whirl), topic, f'modes[{i}].whirl'),
            frequency_hz=freq, damping_ratio=zeta))
    campbell = CampbellResult(
        speeds_rpm=speeds, modes=modes, orders=[float(o) for o in msg.orders],
        critical_speeds=[],
        operating_range_rpm=(float(msg.operating_min_rpm), float(msg.operating_max_rpm)),
        instability_onsets=_decode_onsets(msg.instability_onsets, topic))
    return campbell, str(msg.rig), str(msg.config_sha256)


def encode_prediction_typed(prediction: Prediction, stamp_ns: int = 0) -> tuple:
    """Return (CriticalSpeedArray, CampbellDiagram) of a Prediction, stamped ``stamp_ns``."""
    return (encode_critical_speeds_typed(prediction, stamp_ns),
            encode_campbell_typed(prediction, stamp_ns))


def encode_modes_typed(modes: ModesAtSpeed, stamp_ns: int = 0) -> object:
    """Return a ModesAtSpeed as a rotor_monitor_msgs/ModeArray (``stamp_ns`` the speed's)."""
    cls = _typed('Mode')
    return _header(_typed('ModeArray')(
        speed_rpm=float(modes.speed_rpm),
        modes=[cls(mode_index=int(i), family=_code(FAMILIES, f, 'family'),
                   whirl=_code(WHIRLS, w, 'whirl'), frequency_hz=float(hz),
                   damping_ratio=float(z))
               for i, f, w, hz, z in zip(modes.mode_index, modes.family, modes.whirl,
                                         modes.frequency_hz, modes.damping_ratio)]), stamp_ns)


def _decode_modes_typed(msg, topic):
    """Return the ModesAtSpeed of a ModeArray."""
    modes = list(msg.modes)
    return ModesAtSpeed(
        speed_rpm=float(msg.speed_rpm),
        mode_index=np.array([int(m.mode_index) for m in modes], int),
        frequency_hz=np.array([float(m.frequency_hz) for m in modes]),
        damping_ratio=np.array([float(m.damping_ratio) for m in modes]),
        family=tuple(_name(FAMILIES, int(m.family), topic, f'modes[{i}].family')
                     for i, m in enumerate(modes)),
        whirl=tuple(_name(WHIRLS, int(m.whirl), topic, f'modes[{i}].whirl')
                    for i, m in enumerate(modes)))


def _status(name, level, message, values, hardware_id):
    """Return one DiagnosticStatus (level int 0..3, values str -> str)."""
    ros = _ros()
    return ros.DiagnosticStatus(
        level=bytes([int(level)]), name=str(name), message=str(message),
        hardware_id=str(hardware_id),
        values=[ros.KeyValue(key=str(k), value=str(v)) for k, v in values.items()])


def encode_alarms(statuses, stamp_ns, hardware_id=''):
    """Return a list of AlarmStatus as the ``alarms`` DiagnosticArray."""
    msg = _ros().DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.status = [_status(s.source, s.level, s.message, s.values, hardware_id)
                  for s in statuses]
    return msg


def decode_alarms(msg, topic=TOPIC_ALARMS):
    """Return (stamp_ns, list of AlarmStatus) of an ``alarms`` DiagnosticArray."""
    statuses = []
    for i, s in enumerate(msg.status):
        level = _level_int(s.level)
        if not 0 <= level <= 3:
            raise MessageFormatError(f'{topic}: status[{i}].level={level}, allowed 0..3')
        statuses.append(AlarmStatus(str(s.name), level, str(s.message),
                                    {str(kv.key): str(kv.value) for kv in s.values}))
    return stamp_to_ns(msg.header.stamp), statuses


def encode_overall(levels, stamp_ns, hardware_id=''):
    """Return a list of OverallLevel as the ``vibration/overall`` DiagnosticArray."""
    msg = _ros().DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.status = [_status(o.sensor, o.level, 'overall vibration', {
        key: repr(float(getattr(o, key))) for key in OVERALL_KEYS}, hardware_id)
        for o in levels]
    return msg


def decode_overall(msg, topic=TOPIC_OVERALL):
    """Return the list of OverallLevel of a ``vibration/overall`` DiagnosticArray."""
    stamp_ns = stamp_to_ns(msg.header.stamp)
    levels = []
    for i, s in enumerate(msg.status):
        values = {str(kv.key): str(kv.value) for kv in s.values}
        try:
            numbers = {key: float(values[key]) for key in OVERALL_KEYS}
        except (KeyError, ValueError):
            raise MessageFormatError(
                f'{topic}: status[{i}] ({s.name!r}) values {values} need numbers for '
                f'{OVERALL_KEYS}') from None
        levels.append(OverallLevel(sensor=str(s.name), stamp_ns=stamp_ns,
                                   level=_level_int(s.level), **numbers))
    return levels
