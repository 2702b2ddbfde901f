"""
Write rosbag2 bags (rosbags Writer) of our topics or of raw ros2_socketcan frames.

Records go through the same encoders as the live topics
(:mod:`rotor_monitor.ros.messages`), so a bag replays exactly like the live
graph; raw frames are written as ``can_msgs/msg/Frame`` on ``/from_can_bus``
(classic CAN) and ``ros2_socketcan_msgs/msg/FdFrame`` on ``/from_can_bus_fd``
(CAN FD), the types and topics ros2_socketcan records. Every message is
serialised by rosbags, exactly as DDS sends it (no rclpy padding), so stock
readers (rosbags ``AnyReader.deserialize``, ``mcap-ros2-support``, ``ros2
bag play``) decode every message; the message definitions and each topic's
offered QoS profile are stored in the bag.
"""
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np
from rosbags.interfaces import (
    Nodetype,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys.store import Typestore
from rotor_model.errors import RotorModelError
from rotor_monitor.ingest.source_base import SourceItem
from rotor_monitor.ingest.sources import CAN_FD_FRAME, CAN_FRAME, frame_typestore, JOINT_STATE
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros import messages

if TYPE_CHECKING:  # rclpy for the annotation only: simulate writes bags without ROS
    from rclpy.qos import QoSProfile

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
# rosbag2 writes a zero duration as 0 s 0 ns: "the RMW default" (no deadline, lifespan).
_DEFAULT_TIME = QosTime(sec=0, nsec=0)
# ros2_socketcan's receiver publishes its frames with the rclcpp default QoS.
FRAME_QOS = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                _DEFAULT_TIME, _DEFAULT_TIME, QosLiveliness.SYSTEM_DEFAULT, _DEFAULT_TIME,
                False)


def bag_qos(profile: 'QoSProfile') -> Qos:
    """Return an rclpy QoSProfile as the rosbags Qos stored in ``offered_qos_profiles``."""
    def duration(value):
        sec, nsec = divmod(int(value.nanoseconds), 1_000_000_000)
        return QosTime(sec=sec, nsec=nsec)
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               duration(profile.deadline), duration(profile.lifespan),
               QosLiveliness(int(profile.liveliness)),
               duration(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def _numpy_dtype(name):
    """Return the numpy dtype of a ROS primitive type name ('float64', 'uint8', 'bool')."""
    return np.dtype({'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8,
                     'octet': np.uint8}.get(name, name))


def to_rosbags(msg: Any, msgtype: str, typestore: Typestore) -> Any:
    """
    Return an rclpy message as the rosbags message of ``msgtype`` (same field values).

    Walks ``typestore``'s field definitions: nested messages recursively,
    primitive arrays as numpy arrays (one copy), strings as str.
    """
    _, fields = typestore.fielddefs[msgtype]
    values = {}
    for name, desc in fields:
        value = getattr(msg, name)
        if desc[0] is Nodetype.NAME:
            values[name] = to_rosbags(value, desc[1], typestore)
        elif desc[0] is Nodetype.ARRAY or desc[0] is Nodetype.SEQUENCE:
            element, _ = desc[1]
            if element[0] is Nodetype.NAME:
                values[name] = [to_rosbags(v, element[1], typestore) for v in value]
            elif element[1][0] == 'string':
                values[name] = [str(v) for v in value]
            else:
                values[name] = np.asarray(value, dtype=_numpy_dtype(element[1][0]))
        else:
            values[name] = value
    return typestore.types[msgtype](**values)


class BagRecorder:
    """
    Write SpeedSample / VibrationBlock records or python-can Messages to a new bag.

    ``path`` the bag directory (must not exist); ``storage`` 'mcap' or
    'sqlite3'; ``namespace`` prefix of the topic names ('' -> '/speed').
    The bag time of an item is its stamp (ns).
    """

    def __init__(self, path, storage='mcap', namespace=''):
        if storage not in STORAGES:
            raise RotorModelError(f'bag storage {storage!r}: allowed {sorted(STORAGES)}')
        self.path = Path(path)
        self.namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
        self.typestore = frame_typestore()
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
            self._writer.open()
        except (WriterError, OSError) as err:
            raise RotorModelError(f'bag {self.path}: cannot create ({err})') from None
        self._connections = {}
        self.count = 0
        self._blocks = 0

    def _connection(self, topic, msgtype, qos):
        key = (topic, msgtype)
        if key not in self._connections:
            self._connections[key] = self._writer.add_connection(
                self.namespace + topic, msgtype, typestore=self.typestore,
                offered_qos_profiles=[qos])
        return self._connections[key]

    def _serialize(self, msg, msgtype):
        """Return an rclpy message as standard CDR bytes (rosbags' serializer)."""
        return self.typestore.serialize_cdr(to_rosbags(msg, msgtype, self.typestore), msgtype)

    def write(self, item: SourceItem) -> None:
        """Write one record or python-can Message at its own time stamp."""
        if isinstance(item, SpeedSample):
            stamp_ns = item.stamp_ns
            connection = self._connection('/' + messages.TOPIC_SPEED, JOINT_STATE,
                                          bag_qos(messages.SPEED_QOS))
            data = self._serialize(messages.encode_speed(item), JOINT_STATE)
        elif isinstance(item, VibrationBlock):
            stamp_ns = item.stamp_ns
            # The typed block, its definition stored with it (frame_typestore knows it).
            msgtype = messages.TOPIC_TYPES[messages.TOPIC_VIBRATION]
            connection = self._connection('/' + messages.TOPIC_VIBRATION, msgtype,
                                          bag_qos(messages.VIBRATION_QOS))
            data = self._serialize(messages.encode_vibration_typed(item, self._blocks), msgtype)
            self._blocks += 1
        else:
            stamp_ns = int(round(item.timestamp * 1e9))
            connection, data = self._frame(item, stamp_ns)
        self._writer.write(connection, stamp_ns, data)
        self.count += 1

    def _frame(self, msg, stamp_ns):
        types = self.typestore.types
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id='can')
        payload = np.frombuffer(bytes(msg.data), np.uint8)
        if msg.is_fd:
            frame = types[CAN_FD_FRAME](
                header=header, id=msg.arbitration_id, is_extended=msg.is_extended_id,
                is_error=msg.is_error_frame, len=len(payload), data=payload)
            msgtype, topic = CAN_FD_FRAME, '/from_can_bus_fd'
        else:
            data = np.zeros(8, np.uint8)
            data[:len(payload)] = payload
            frame = types[CAN_FRAME](
                header=header, id=msg.arbitration_id, is_rtr=msg.is_remote_frame,
                is_extended=msg.is_extended_id, is_error=msg.is_error_frame, dlc=msg.dlc,
                data=data)
            msgtype, topic = CAN_FRAME, '/from_can_bus'
        return (self._connection(topic, msgtype, FRAME_QOS),
                self.typestore.serialize_cdr(frame, msgtype))

    def close(self) -> None:
        """Finish the bag (index, metadata.yaml)."""
        self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
