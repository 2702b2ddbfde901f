"""
Message types a bag replay reads, and their rosbags typestores and deserialisation.

Our ``speed`` / ``vibration`` topic types (the typed VibrationBlock and the
PointCloud2 of older recordings) and the raw CAN frames of ros2_socketcan
(``can_msgs/msg/Frame``, ``ros2_socketcan_msgs/msg/FdFrame``).
"""
from __future__ import annotations

import functools
import struct
from typing import Any

import can
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rosbags.typesys.store import Typestore
from rotor_monitor.ros.encoding import stamp_to_ns
from rotor_monitor.ros.messages import LEGACY_TYPES, TOPIC_SPEED, TOPIC_TYPES, TOPIC_VIBRATION
from rotor_monitor.ros.msg_definitions import register_msgs

JOINT_STATE = TOPIC_TYPES[TOPIC_SPEED]
POINT_CLOUD = LEGACY_TYPES[TOPIC_VIBRATION]
# Vibration blocks: the typed message, and the PointCloud2 of older recordings.
VIBRATION_TYPES = (TOPIC_TYPES[TOPIC_VIBRATION], POINT_CLOUD)
CAN_FRAME = 'can_msgs/msg/Frame'
CAN_FD_FRAME = 'ros2_socketcan_msgs/msg/FdFrame'
FRAME_TYPES = (CAN_FRAME, CAN_FD_FRAME)
# ros2_socketcan message definitions (can_msgs from ros_canopen, FdFrame from ros2_socketcan).
FRAME_MSGDEF = ('std_msgs/Header header\nuint32 id\nbool is_rtr\nbool is_extended\n'
                'bool is_error\nuint8 dlc\nuint8[8] data\n')
FD_FRAME_MSGDEF = ('std_msgs/Header header\nuint32 id\nbool is_extended\nbool is_error\n'
                   'uint8 len\nuint8[] data\n')


def frame_typestore() -> Typestore:
    """Return a ROS 2 Kilted typestore that also knows the ros2_socketcan and our types."""
    typestore = get_typestore(Stores.ROS2_KILTED)
    typestore.register(get_types_from_msg(FRAME_MSGDEF, CAN_FRAME))
    typestore.register(get_types_from_msg(FD_FRAME_MSGDEF, CAN_FD_FRAME))
    return register_msgs(typestore)


def is_service_event(topic: str, msgtype: str) -> bool:
    """Return whether a topic is a ROS 2 service-introspection topic (``*/srv/*_Event``)."""
    return topic.endswith('/_service_event') or ('/srv/' in msgtype and msgtype.endswith('_Event'))


def types_of_definition(definition: str, msgtype: str, encoding: str) -> dict[str, Any]:
    """Return the message types (rosbags fielddefs) of one stored definition, msg or idl."""
    if encoding.lower().startswith('ros2idl') or encoding.lower() == 'idl':
        return get_types_from_idl(definition)
    return get_types_from_msg(definition, msgtype)


@functools.lru_cache(maxsize=64)
def stored_typestore(definition: str, msgtype: str, encoding: str) -> Typestore:
    """
    Return a typestore of the definition of ``msgtype`` a bag stores (``encoding`` msg or idl).

    Kept for the next bag (or the next opening of this one) storing the same
    text: parsing it takes longer than reading a minute of speed samples.
    Raises what rosbags' parsers raise for a definition they cannot read.
    """
    store = get_typestore(Stores.EMPTY)
    store.register(types_of_definition(definition, msgtype, encoding))
    store.get_msgdef(msgtype)
    return store


def frame_message(msg: Any, msgtype: str, time_ns: int) -> can.Message:
    """
    Return a ros2_socketcan frame message (rosbags) as a python-can Message.

    Its ``header.stamp``, else the bag's record time ``time_ns`` (ns), becomes
    the timestamp (s).
    """
    stamp = (stamp_to_ns(msg.header.stamp) or time_ns) * 1e-9
    if msgtype == CAN_FD_FRAME:
        data = bytes(msg.data[:int(msg.len)])
        return can.Message(timestamp=stamp, arbitration_id=int(msg.id),
                           is_extended_id=bool(msg.is_extended), is_fd=True,
                           is_error_frame=bool(msg.is_error), data=data)
    data = bytes(msg.data[:int(msg.dlc)])
    return can.Message(timestamp=stamp, arbitration_id=int(msg.id),
                       is_extended_id=bool(msg.is_extended), is_remote_frame=bool(msg.is_rtr),
                       is_error_frame=bool(msg.is_error), dlc=int(msg.dlc), data=data)


def _deserialize_padded(typestore: Typestore, raw: bytes, msgtype: str) -> Any:
    """
    Deserialise CDR that rclpy padded to 8 bytes (bags this project wrote before 2026-12).

    ``rclpy.serialization.serialize_message`` adds up to 7 bytes that DDS
    never sends, which ``Typestore.deserialize_cdr`` rejects beyond 3; more
    than 7 bytes left over is still a SerdeError.
    """
    msgdef = typestore.get_msgdef(msgtype)
    if len(raw) < 4 or raw[0] != 0:
        raise SerdeError(f'{msgtype}: not a CDR message (header {bytes(raw[:4]).hex()})')
    func = msgdef.deserialize_cdr_le if raw[1] & 1 else msgdef.deserialize_cdr_be
    try:
        message, pos = func(raw[4:], 0, msgdef.cls, typestore)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError) as err:
        raise SerdeError(f'{msgtype}: cannot deserialise: {err}') from None
    if pos + 4 + 7 < len(raw):
        raise SerdeError(f'{msgtype}: message is {len(raw)} bytes, its fields end at {pos + 4}')
    return message


def deserialize(typestore: Typestore, raw: bytes, msgtype: str) -> Any:
    """
    Deserialise one CDR message; our own topic types also as the older padded bags hold them.

    Raises SerdeError for bytes that are not a message of ``msgtype``.
    """
    try:
        return typestore.deserialize_cdr(raw, msgtype)
    except (SerdeError, struct.error, UnicodeDecodeError, ValueError, IndexError) as err:
        if msgtype not in (JOINT_STATE, POINT_CLOUD):
            raise SerdeError(f'{msgtype}: cannot deserialise: {err}') from None
    return _deserialize_padded(typestore, raw, msgtype)
