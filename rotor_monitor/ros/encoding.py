"""
Record <-> message codecs of the stream topics: speed, vibration, alarms, overall.

The contract they follow (fields, units, legacy formats) is written in
:mod:`rotor_monitor.ros.messages`; the model/* codecs are in
:mod:`rotor_monitor.ros.prediction_encoding`. Encoders build rclpy messages
(rosbags' classes of the same types without ROS); decoders read rclpy and
rosbags-deserialised messages alike and raise MessageFormatError naming the
topic and field. The helpers before the codecs (stamps, categorical codes,
finite numbers) are shared with prediction_encoding.
"""
from __future__ import annotations

import array
from collections.abc import Iterable, Sequence
import functools
import importlib
import math
import types
from typing import Any, cast

import numpy as np
from rotor_model.results import FAMILIES, Family, Whirl, WHIRLS
from rotor_monitor.ingest.can_codec import ACCELERATION_UNITS
from rotor_monitor.records import AlarmStatus, OverallLevel, SpeedSample, VibrationBlock
from rotor_monitor.ros.messages import (
    MAX_SAMPLE_RATE_HZ,
    MessageFormatError,
    msg_class,
    MSGS_PACKAGE,
    OVERALL_KEYS,
    POINT_FIELD_FLOAT32,
    SAMPLE_RATE_KEY,
    TOPIC_ALARMS,
    TOPIC_OVERALL,
    TOPIC_SPEED,
    TOPIC_VIBRATION,
)

__all__ = [
    'RosMessage', 'stamp_to_ns', 'ns_to_stamp', 'encode_vibration', 'encode_vibration_typed',
    'decode_vibration', 'typed_block', 'cloud_block', 'encode_speed', 'decode_speed',
    'speed_sample', 'encode_alarms', 'decode_alarms', 'encode_overall', 'decode_overall',
]

# A ROS message object: an rclpy class instance, or rosbags' deserialised dataclass.
RosMessage = Any


@functools.cache
def ros_classes() -> types.SimpleNamespace:
    """
    Return the common_interfaces classes the encoders build: rclpy's, imported on first use.

    Without ROS (the offline replay) they are rosbags' typestore classes of the
    same types, which the decoders read alike; the offline path only encodes the
    model/* tables (``table_msg``, keyword construction works for both).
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


def typed_class(name: str) -> Any:
    """Return the rclpy class of rotor_monitor_msgs/msg/``name`` (its constants typed Any)."""
    return msg_class(f'{MSGS_PACKAGE}/msg/{name}')


def stamp_to_ns(stamp: RosMessage) -> int:
    """Return a builtin_interfaces/Time (rclpy or rosbags) as integer ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> RosMessage:
    """Return integer ns as a builtin_interfaces/Time."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return ros_classes().Time(sec=sec, nanosec=nanosec)


def set_stamp(msg: RosMessage, stamp_ns: int) -> RosMessage:
    """Set ``msg.header.stamp`` to ``stamp_ns``; return ``msg``."""
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def split_meta(text: str) -> tuple[str, dict[str, str]]:
    """Split ``'head;k=v;k2=v2'`` into ('head', {'k': 'v', 'k2': 'v2'})."""
    head, *items = text.split(';')
    meta = {}
    for item in items:
        key, sep, value = item.partition('=')
        if sep:
            meta[key.strip()] = value.strip()
    return head, meta


def code_of(names: Sequence[str], value: str, what: str) -> int:
    """Return the index of ``value`` in the categorical tuple ``names`` (FAMILIES, WHIRLS)."""
    if value not in names:
        raise MessageFormatError(f'{what}={value!r}, allowed {tuple(names)}')
    return names.index(value)


def _name_of(names: Sequence[str], code: float, topic: str, what: str) -> str:
    """Return the categorical name for integer ``code`` (inverse of ``code_of``)."""
    if not -0.5 < code < len(names) - 0.5:  # also False for NaN
        raise MessageFormatError(
            f'{topic}: {what} code {float(code)!r}, allowed 0..{len(names) - 1}')
    return names[int(round(code))]


def family_of(code: float, topic: str, what: str) -> Family:
    """Return the mode family of ``code``, an index into FAMILIES; raise naming ``what``."""
    return cast(Family, _name_of(FAMILIES, code, topic, what))


def whirl_of(code: float, topic: str, what: str) -> Whirl:
    """Return the whirl direction of ``code``, an index into WHIRLS; raise naming ``what``."""
    return cast(Whirl, _name_of(WHIRLS, code, topic, what))


def finite(value: float, topic: str, what: str) -> float:
    """Return ``value`` as float; raise naming ``what`` when it is NaN or infinite."""
    value = float(value)
    if not math.isfinite(value):
        raise MessageFormatError(f'{topic}: {what}={value!r}, must be a finite number')
    return value


def _level_int(level: bytes | int) -> int:
    """DiagnosticStatus.level as int (bytes in rclpy, int in rosbags)."""
    if isinstance(level, (bytes, bytearray)):
        if len(level) != 1:
            raise MessageFormatError(f'level={bytes(level)!r}, must be one byte 0..3')
        return level[0]
    return int(level)


def _bytes_view(values: np.ndarray, dtype: str) -> array.array:
    """Copy a C-contiguous numpy array into an array.array('B') in one memcpy."""
    buf = array.array('B')
    buf.frombytes(np.ascontiguousarray(values, dtype=dtype).data.cast('B'))
    return buf


def _block_samples(block: VibrationBlock) -> np.ndarray:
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


# -- vibration ---------------------------------------------------------------------------------

def encode_vibration_typed(block: VibrationBlock, sequence: int = 0) -> RosMessage:
    """
    Return a VibrationBlock record as a rotor_monitor_msgs/VibrationBlock.

    ``block.samples`` (n_samples, n_channels) m/s^2 is written as float32
    row-major with one memory copy; ``sequence`` is the publisher's block counter.
    """
    samples = _block_samples(block)
    cls = typed_class('VibrationBlock')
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


def encode_vibration(block: VibrationBlock) -> RosMessage:
    """
    Return a VibrationBlock as a legacy sensor_msgs/PointCloud2 (see the contract).

    ``block.samples`` (n_samples, n_channels) is written as little-endian
    float32 with one memory copy.
    """
    samples = _block_samples(block)
    n_samples, n_channels = samples.shape
    ros = ros_classes()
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


def decode_vibration(msg: RosMessage, topic: str = TOPIC_VIBRATION) -> VibrationBlock:
    """
    Return a VibrationBlock from a typed VibrationBlock or a legacy PointCloud2.

    Either as an rclpy or a rosbags message. ``samples`` (n_samples,
    n_channels) float32 m/s^2 is a zero-copy view of the message buffer
    (converted when a typed block's units are 'g'). Raises MessageFormatError
    naming ``topic`` and the field.
    """
    if hasattr(msg, 'sample_rate_hz'):
        return typed_block(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                           msg.sample_rate_hz, msg.channels, msg.units, msg.n_samples,
                           msg.samples, topic)
    return cloud_block(stamp_to_ns(msg.header.stamp), msg.header.frame_id, msg.fields,
                       msg.height, msg.width, msg.point_step, msg.data, msg.is_bigendian,
                       topic)


def _unit_factor(unit: str, topic: str, i: int, channel: str) -> float:
    """Return the factor from a VibrationBlock unit string to m/s^2."""
    try:
        return ACCELERATION_UNITS[str(unit).strip()]
    except KeyError:
        raise MessageFormatError(
            f'{topic}: units[{i}] ({channel!r}) {str(unit)!r}, allowed '
            f'{tuple(ACCELERATION_UNITS)}') from None


def typed_block(stamp_ns: int, frame_id: str, sample_rate_hz: float, channels: Iterable[str],
                units: Iterable[str], n_samples: int, samples: Any,
                topic: str = TOPIC_VIBRATION) -> VibrationBlock:
    """
    Return the VibrationBlock record of the fields of a rotor_monitor_msgs/VibrationBlock.

    ``stamp_ns`` header stamp (ns); ``samples`` the flat float32 sequence
    (n_samples * n_channels,) in ``units`` (viewed, not copied, when all are
    m/s^2). Raises MessageFormatError naming ``topic`` and the field.
    """
    rate = float(sample_rate_hz)
    if not 0 < rate <= MAX_SAMPLE_RATE_HZ:
        raise MessageFormatError(
            f'{topic}: sample_rate_hz={rate!r}, allowed (0, {MAX_SAMPLE_RATE_HZ:g}] Hz')
    names = tuple(str(c) for c in channels)
    n_channels = len(names)
    if not n_channels:
        raise MessageFormatError(f'{topic}: channels is empty, need one name per channel')
    if len(set(names)) != n_channels:
        raise MessageFormatError(f'{topic}: channels {names} repeat a channel; each '
                                 'channel needs its own name')
    units = list(units)
    if len(units) != n_channels:
        raise MessageFormatError(
            f'{topic}: units has {len(units)} entries for {n_channels} channels {names}')
    n_samples = int(n_samples)
    if n_samples == 0:
        raise MessageFormatError(f'{topic}: n_samples=0, a block needs at least one sample')
    values = np.asarray(samples, dtype=np.float32)
    if values.size != n_samples * n_channels:
        raise MessageFormatError(
            f'{topic}: samples has {values.size} values, n_samples*channels is '
            f'{n_samples * n_channels}')
    values = values.reshape(n_samples, n_channels)
    factors = np.array([_unit_factor(u, topic, i, c)
                        for i, (u, c) in enumerate(zip(units, names))], np.float32)
    if np.any(factors != 1.0):
        values = values * factors
    return VibrationBlock(stamp_ns=stamp_ns, sample_rate_hz=rate, channels=names,
                          samples=values, frame_id=str(frame_id))


def cloud_block(stamp_ns: int, frame_id: str, fields: Iterable[Any], height: int, width: int,
                point_step: int, data: Any, is_bigendian: bool,
                topic: str = TOPIC_VIBRATION) -> VibrationBlock:
    """
    Return the VibrationBlock record of the fields of a legacy PointCloud2 sample block.

    ``stamp_ns`` header stamp (ns); ``frame_id`` the header's, with
    ``;sample_rate_hz=<Hz>``; ``fields`` PointField-like objects (``name``,
    ``offset``, ``datatype``, ``count``); ``data`` the point bytes (buffer,
    viewed, not copied, when little-endian). Raises MessageFormatError naming
    ``topic`` and the field.
    """
    frame, meta = split_meta(str(frame_id))
    try:
        sample_rate_hz = float(meta[SAMPLE_RATE_KEY])
    except (KeyError, ValueError):
        raise MessageFormatError(
            f'{topic}: header.frame_id={frame_id!r} lacks '
            f"';{SAMPLE_RATE_KEY}=<Hz>'") from None
    if not 0 < sample_rate_hz <= MAX_SAMPLE_RATE_HZ:
        raise MessageFormatError(
            f'{topic}: header.frame_id {SAMPLE_RATE_KEY}={sample_rate_hz!r}, allowed (0, '
            f'{MAX_SAMPLE_RATE_HZ:g}] Hz')
    fields = list(fields)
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
    height, width = int(height), int(width)
    if height != 1:
        raise MessageFormatError(f'{topic}: height={height}, must be 1 (samples along width)')
    if width == 0:
        raise MessageFormatError(f'{topic}: width=0, a block needs at least one sample')
    if int(point_step) != 4 * n_channels:
        raise MessageFormatError(
            f'{topic}: point_step={int(point_step)}, must be {4 * n_channels} '
            f'for {n_channels} float32 channels')
    raw = np.frombuffer(data, dtype=np.uint8)
    if raw.size != width * 4 * n_channels:
        raise MessageFormatError(
            f'{topic}: data has {raw.size} bytes, width*point_step is {width * 4 * n_channels}')
    samples = raw.view('>f4' if is_bigendian else '<f4').reshape(width, n_channels)
    if is_bigendian:
        samples = samples.astype(np.float32)
    return VibrationBlock(
        stamp_ns=stamp_ns, sample_rate_hz=sample_rate_hz,
        channels=channels, samples=samples, frame_id=frame)


# -- speed -------------------------------------------------------------------------------------

def encode_speed(sample: SpeedSample) -> RosMessage:
    """Return a SpeedSample as a sensor_msgs/JointState (velocity rad/s, position rad)."""
    velocity = np.asarray(sample.velocity_rad_s, dtype=np.float64).ravel()
    if velocity.size != len(sample.names):
        raise MessageFormatError(
            f'speed: {velocity.size} velocities for {len(sample.names)} names')
    msg = ros_classes().JointState()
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


def decode_speed(msg: RosMessage, topic: str = TOPIC_SPEED) -> SpeedSample:
    """Return a SpeedSample from a JointState (rclpy or rosbags message)."""
    return speed_sample(stamp_to_ns(msg.header.stamp), tuple(map(str, msg.name)),
                        msg.velocity, msg.position, topic)


def speed_sample(stamp_ns: int, names: tuple[str, ...], velocity: Any, position: Any,
                 topic: str = TOPIC_SPEED) -> SpeedSample:
    """
    Return the SpeedSample of the fields of a JointState.

    ``stamp_ns`` header stamp (ns); ``names`` (n_shafts,); ``velocity``
    (n_shafts,) rad/s and ``position`` (n_shafts,) rad or empty, float64
    sequences (copied). Raises MessageFormatError naming ``topic`` and the field.
    """
    if not names:
        raise MessageFormatError(f'{topic}: name is empty, need one entry per shaft')
    velocity = np.array(velocity, dtype=np.float64)
    if velocity.size != len(names):
        raise MessageFormatError(
            f'{topic}: velocity has {velocity.size} entries for {len(names)} names {names}')
    position_rad = None
    if len(position):
        position_rad = np.array(position, dtype=np.float64)
        if position_rad.size != len(names):
            raise MessageFormatError(
                f'{topic}: position has {position_rad.size} entries, must be 0 or {len(names)}')
    return SpeedSample(stamp_ns, names, velocity, position_rad)


# -- alarms and overall levels (diagnostic_msgs/DiagnosticArray) ------------------------------

def _status(name: str, level: int, message: str, values: dict[str, str],
            hardware_id: str) -> RosMessage:
    """Return one DiagnosticStatus (level int 0..3, values str -> str)."""
    ros = ros_classes()
    return ros.DiagnosticStatus(
        level=bytes([int(level)]), name=str(name), message=str(message),
        hardware_id=str(hardware_id),
        values=[ros.KeyValue(key=str(k), value=str(v)) for k, v in values.items()])


def encode_alarms(statuses: Iterable[AlarmStatus], stamp_ns: int,
                  hardware_id: str = '') -> RosMessage:
    """Return a list of AlarmStatus as the ``alarms`` DiagnosticArray."""
    msg = ros_classes().DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.status = [_status(s.source, s.level, s.message, s.values, hardware_id)
                  for s in statuses]
    return msg


def decode_alarms(msg: RosMessage, topic: str = TOPIC_ALARMS) -> tuple[int, list[AlarmStatus]]:
    """Return (stamp_ns, list of AlarmStatus) of an ``alarms`` DiagnosticArray."""
    statuses = []
    for i, s in enumerate(msg.status):
        level = _level_int(s.level)
        if not 0 <= level <= 3:
            raise MessageFormatError(f'{topic}: status[{i}].level={level}, allowed 0..3')
        statuses.append(AlarmStatus(str(s.name), level, str(s.message),
                                    {str(kv.key): str(kv.value) for kv in s.values}))
    return stamp_to_ns(msg.header.stamp), statuses


def encode_overall(levels: Iterable[OverallLevel], stamp_ns: int,
                   hardware_id: str = '') -> RosMessage:
    """Return a list of OverallLevel as the ``vibration/overall`` DiagnosticArray."""
    msg = ros_classes().DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.status = [_status(o.sensor, o.level, 'overall vibration', {
        key: repr(float(getattr(o, key))) for key in OVERALL_KEYS}, hardware_id)
        for o in levels]
    return msg


def decode_overall(msg: RosMessage, topic: str = TOPIC_OVERALL) -> list[OverallLevel]:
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
