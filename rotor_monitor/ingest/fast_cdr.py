"""
Direct CDR decoders of our stream topics' messages, for replaying bags fast.

A bag replay spends most of its time building rosbags message objects that
are thrown away once the record is made. The decoders here read the record's
fields straight from the little-endian CDR bytes (``struct`` and
``numpy.frombuffer``) of ``sensor_msgs/msg/JointState``,
``rotor_monitor_msgs/msg/VibrationBlock`` and ``sensor_msgs/msg/PointCloud2``,
and build the record with the same codec as every other path
(:func:`~rotor_monitor.ros.encoding.speed_sample`, ``typed_block``,
``cloud_block``), so the records and the contract errors are those of
``rosbags`` deserialisation + ``decode_speed`` / ``decode_vibration``.

A decoder returns None for bytes it does not vouch for (big-endian, a string
or sequence that does not fit, bytes left over, anything rosbags might
reject): the caller then deserialises with rosbags, which decodes them or
says why not. :func:`fast_decoder` gives one only for a bag whose message
definition has exactly the layout written here.

CDR (XCDR1): a 4-byte encapsulation header (``00 01``: little-endian), then
the fields, each aligned to its size relative to the end of the header;
strings and sequences are a uint32 length then the bytes (strings with their
NUL) or elements; a sequence's elements are aligned only when it has any.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import struct
from typing import Any, NamedTuple

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros.encoding import cloud_block, speed_sample, typed_block
from rotor_monitor.ros.messages import LEGACY_TYPES, TOPIC_SPEED, TOPIC_TYPES, TOPIC_VIBRATION

__all__ = ['FastDecoder', 'fast_decoder', 'layout']

# A record of the raw message bytes (and topic name, for errors), or None: "ask rosbags".
FastDecoder = Callable[[bytes, str], SpeedSample | VibrationBlock | None]

_HEADER = 4  # bytes of the CDR encapsulation header; alignment counts from its end
_LITTLE_ENDIAN = b'\x00\x01'
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')  # header.stamp sec, nanosec
_F64 = struct.Struct('<d')
_U32X2 = struct.Struct('<II')
_U32X3 = struct.Struct('<III')
_U32_U8 = struct.Struct('<IB')  # PointField offset, datatype
_BOOL = struct.Struct('<?')
_U64 = struct.Struct('<Q')
_F8, _F4, _U1 = np.dtype('<f8'), np.dtype('<f4'), np.dtype('<u1')
# Bytes a message may have after its last field: CDR pads to 4; rclpy's
# serialize_message to 8, which bag_types.deserialize accepts for JointState
# and PointCloud2 (bags this project wrote before 2026-12).
_CDR_PAD = 3
_RCLPY_PAD = 7


@dataclass(frozen=True, slots=True)
class _PointField:
    """A sensor_msgs/PointField's values (what ``cloud_block`` reads of one)."""

    name: str
    offset: int
    datatype: int
    count: int


class _Refused(Exception):
    """Bytes the fast decoder does not vouch for (rosbags decides)."""


def _align8(pos: int) -> int:
    """Return ``pos`` (offset in the message bytes) aligned to 8 from the header's end."""
    return ((pos - _HEADER + 7) & -8) + _HEADER


def _align4(pos: int) -> int:
    """Return ``pos`` aligned to 4 (the header is 4 bytes, so also from its end)."""
    return (pos + 3) & -4


def _string(raw: bytes, pos: int) -> tuple[str, int]:
    """Return (the CDR string at aligned ``pos``, the offset after it)."""
    (size,) = _U32.unpack_from(raw, pos)
    end = pos + 4 + size
    if size < 1 or end > len(raw) or raw[end - 1] != 0:
        raise _Refused
    return raw[pos + 4:end - 1].decode(), end


def _strings(raw: bytes, pos: int) -> tuple[list[str], int]:
    """Return (the CDR string sequence at ``pos``, the offset after it)."""
    pos = _align4(pos)
    (count,) = _U32.unpack_from(raw, pos)
    pos += 4
    if pos + 5 * count > len(raw):  # 5: the smallest string (length and NUL)
        raise _Refused
    values = []
    for _ in range(count):
        value, pos = _string(raw, _align4(pos))
        values.append(value)
    return values, pos


def _array(raw: bytes, pos: int, dtype: np.dtype) -> tuple[np.ndarray, int]:
    """Return (a read-only view of the primitive ``dtype`` sequence at ``pos``, the end)."""
    pos = _align4(pos)
    (count,) = _U32.unpack_from(raw, pos)
    pos += 4
    if count and dtype.itemsize == 8:
        pos = _align8(pos)
    end = pos + dtype.itemsize * count
    if end > len(raw):
        raise _Refused
    return np.frombuffer(raw, dtype, count, pos), end


def _stamp_ns(raw: bytes) -> int:
    """Return the header stamp (ns) of a message's CDR bytes."""
    sec, nanosec = _STAMP.unpack_from(raw, _HEADER)
    return sec * 1_000_000_000 + nanosec


def _header(raw: bytes) -> tuple[int, str, int]:
    """Return (header stamp ns, frame_id, the offset after the header) of LE CDR bytes."""
    if raw[:2] != _LITTLE_ENDIAN:
        raise _Refused
    frame_id, pos = _string(raw, _HEADER + 8)
    return _stamp_ns(raw), frame_id, pos


def _ends(raw: bytes, pos: int, pad: int) -> None:
    """Refuse bytes with more than ``pad`` bytes after the last field (at ``pos``)."""
    if pos + pad < len(raw):
        raise _Refused


class _Layout(NamedTuple):
    """Where one JointState's fields lie, for the next message of the same layout."""

    size: int  # bytes of the message
    names_end: int  # offset after ``name``; raw[_NAMES:names_end] is frame_id and name
    fixed: bytes  # raw[_NAMES:names_end]
    names: tuple[str, ...]
    counts: struct.Struct  # the position, velocity, effort counts, unpacked at names_end
    lengths: tuple[int, int, int]
    position: int  # offset of the first position value
    velocity: int  # offset of the first velocity value
    # The position and velocity values as one float64 run: (offset, count, velocity slice,
    # position slice or None), None when speed_sample must check the counts (it refuses them).
    values: tuple[int, int, slice, slice | None] | None


_NAMES = _HEADER + 8  # offset of header.frame_id: frame_id and name follow the stamp


class _JointStates:
    """
    Decoder of one topic's sensor_msgs/JointState bytes (a FastDecoder).

    A speed topic's messages differ in stamps and values only: the decoder
    remembers the last message's layout (frame_id, names and sequence lengths,
    hence every offset) and reads a message with the same bytes there without
    parsing it again; any other message is parsed field by field.
    """

    def __init__(self) -> None:
        self._layout: _Layout | None = None

    def __call__(self, raw: bytes, topic: str = TOPIC_SPEED) -> SpeedSample | None:
        """Return the SpeedSample of the message bytes ``raw`` (None: not vouched for)."""
        layout = self._layout
        if (layout is None or len(raw) != layout.size or raw[:2] != _LITTLE_ENDIAN
                or raw[_NAMES:layout.names_end] != layout.fixed
                or layout.counts.unpack_from(raw, layout.names_end) != layout.lengths):
            layout = self._layout = self._parse(raw)
            if layout is None:
                return None
        if layout.values is not None:  # counts that speed_sample accepts: one copy of both
            first, count, velocity, position = layout.values
            values = np.frombuffer(raw, _F8, count, first).copy()
            return SpeedSample(_stamp_ns(raw), layout.names, values[velocity],
                               None if position is None else values[position])
        n_position, n_velocity, _ = layout.lengths
        return speed_sample(_stamp_ns(raw), layout.names,
                            np.frombuffer(raw, _F8, n_velocity, layout.velocity),
                            np.frombuffer(raw, _F8, n_position, layout.position), topic)

    @staticmethod
    def _parse(raw: bytes) -> _Layout | None:
        """Return the layout of JointState bytes ``raw``, or None if not vouched for."""
        try:
            _, _, names_end = _header(raw)
            names, names_end = _strings(raw, names_end)
            starts, pos = [], names_end
            for _ in range(3):  # position, velocity, effort
                starts.append(_align4(pos))
                values, pos = _array(raw, pos, _F8)
                starts.append(pos - 8 * len(values))
            _ends(raw, pos, _RCLPY_PAD)
        except (_Refused, struct.error, UnicodeDecodeError, ValueError):
            return None
        gaps = [starts[0] - names_end, starts[2] - starts[0] - 4, starts[4] - starts[2] - 4]
        counts = struct.Struct('<' + ''.join(f'{gap}xI' for gap in gaps))
        lengths = counts.unpack_from(raw, names_end)
        n_position, n_velocity, _ = lengths
        run = None
        if names and n_velocity == len(names) and n_position in (0, len(names)):
            # Both sequences start 8-aligned from the header's end: whole float64s apart.
            first = starts[1] if n_position else starts[3]
            skip = (starts[3] - first) // 8
            run = (first, skip + n_velocity, slice(skip, skip + n_velocity),
                   slice(0, n_position) if n_position else None)
        return _Layout(len(raw), names_end, raw[_NAMES:names_end], tuple(names), counts,
                       lengths, starts[1], starts[3], run)


def _typed(raw: bytes, topic: str = TOPIC_VIBRATION) -> VibrationBlock | None:
    """Return the VibrationBlock of a rotor_monitor_msgs/VibrationBlock's CDR bytes (or None)."""
    try:
        stamp_ns, frame_id, pos = _header(raw)
        pos = _align8(pos)
        (rate,) = _F64.unpack_from(raw, pos)
        channels, pos = _strings(raw, pos + 8)
        units, pos = _strings(raw, pos)
        _, pos = _strings(raw, pos)  # sensor_frames: not part of the record
        pos = _align4(pos)
        (n_samples,) = _U32.unpack_from(raw, pos)
        samples, pos = _array(raw, pos + 4, _F4)
        _U64.unpack_from(raw, _align8(pos))  # sequence: not part of the record
        _ends(raw, _align8(pos) + 8, _CDR_PAD)
    except (_Refused, struct.error, UnicodeDecodeError, ValueError):
        return None
    return typed_block(stamp_ns, frame_id, rate, channels, units, n_samples, samples, topic)


def _cloud(raw: bytes, topic: str = TOPIC_VIBRATION) -> VibrationBlock | None:
    """Return the VibrationBlock of a legacy sensor_msgs/PointCloud2's CDR bytes (or None)."""
    try:
        stamp_ns, frame_id, pos = _header(raw)
        pos = _align4(pos)
        height, width, count = _U32X3.unpack_from(raw, pos)
        pos += 12
        if pos + count > len(raw):  # 1: rosbags' least size of a nested message
            raise _Refused
        fields = []
        for _ in range(count):
            name, pos = _string(raw, _align4(pos))
            offset, datatype = _U32_U8.unpack_from(raw, _align4(pos))
            pos = _align4(_align4(pos) + 5)
            (point_count,) = _U32.unpack_from(raw, pos)
            pos += 4
            fields.append(_PointField(name, offset, datatype, point_count))
        (is_bigendian,) = _BOOL.unpack_from(raw, pos)
        point_step, _ = _U32X2.unpack_from(raw, _align4(pos + 1))  # row_step: unused
        data, pos = _array(raw, _align4(pos + 1) + 8, _U1)
        _BOOL.unpack_from(raw, pos)  # is_dense: unused
        _ends(raw, pos + 1, _RCLPY_PAD)
    except (_Refused, struct.error, UnicodeDecodeError, ValueError):
        return None
    return cloud_block(stamp_ns, frame_id, fields, height, width, point_step, data,
                       is_bigendian, topic)


def layout(typestore: Typestore, msgtype: str) -> tuple:
    """
    Return the wire layout of ``msgtype`` in ``typestore``: ((field, type), ...), nested.

    A type is a (base type name, string bound) pair, a nested layout, or
    (node kind, element type, array length) for arrays and sequences; constants
    are left out (they are not on the wire).
    """
    def node(desc: Any) -> Any:
        kind, rest = desc
        if kind == Nodetype.NAME:
            return layout(typestore, rest)
        if kind == Nodetype.BASE:
            return tuple(rest)
        element, length = rest
        return kind.name.lower(), node(element), length
    return tuple((name, node(desc)) for name, desc in typestore.fielddefs[msgtype][1])


_STRING = ('string', 0)
_F64S = ('sequence', ('float64', 0), 0)
_STRINGS = ('sequence', _STRING, 0)
_STD_HEADER = (('stamp', (('sec', ('int32', 0)), ('nanosec', ('uint32', 0)))),
               ('frame_id', _STRING))
# The layouts the decoders above read, and what makes a topic's decoder.
_DECODERS: dict[str, tuple[tuple, Callable[[], FastDecoder]]] = {
    TOPIC_TYPES[TOPIC_SPEED]: (
        (('header', _STD_HEADER), ('name', _STRINGS), ('position', _F64S),
         ('velocity', _F64S), ('effort', _F64S)), _JointStates),
    TOPIC_TYPES[TOPIC_VIBRATION]: (
        (('header', _STD_HEADER), ('sample_rate_hz', ('float64', 0)), ('channels', _STRINGS),
         ('units', _STRINGS), ('sensor_frames', _STRINGS), ('n_samples', ('uint32', 0)),
         ('samples', ('sequence', ('float32', 0), 0)), ('sequence', ('uint64', 0))),
        lambda: _typed),
    LEGACY_TYPES[TOPIC_VIBRATION]: (
        (('header', _STD_HEADER), ('height', ('uint32', 0)), ('width', ('uint32', 0)),
         ('fields', ('sequence', (('name', _STRING), ('offset', ('uint32', 0)),
                                  ('datatype', ('uint8', 0)), ('count', ('uint32', 0))), 0)),
         ('is_bigendian', ('bool', 0)), ('point_step', ('uint32', 0)),
         ('row_step', ('uint32', 0)), ('data', ('sequence', ('uint8', 0), 0)),
         ('is_dense', ('bool', 0))), lambda: _cloud),
}


def fast_decoder(typestore: Typestore, msgtype: str) -> FastDecoder | None:
    """
    Return a direct decoder of ``msgtype`` as ``typestore`` defines it (one per topic), or None.

    None when the type is none of ours or its definition (the one a bag stores)
    is not the layout the decoder reads, or the typestore bounds sequences
    (rosbags' ``max_sequence_length``): then rosbags deserialises every message.
    """
    known = _DECODERS.get(msgtype)
    if known is None or typestore.max_sequence_length < 2**32 - 1:
        return None
    try:
        matches = layout(typestore, msgtype) == known[0]
    except KeyError:  # a nested type the store does not hold
        return None
    return known[1]() if matches else None
