"""
Write rosbag2 bags (rosbags Writer) of our topics or of raw ros2_socketcan frames.

Records go through the same encoders as the live topics
(:mod:`rotor_monitor.messages`, serialised by rclpy), so a bag replays exactly
like the live graph; raw frames are written as ``can_msgs/msg/Frame`` on
``/from_can_bus`` (classic CAN) and ``ros2_socketcan_msgs/msg/FdFrame`` on
``/from_can_bus_fd`` (CAN FD), the types and topics ros2_socketcan records,
with their message definitions stored in the bag.
"""
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rotor_model.errors import RotorModelError

from rotor_monitor.messages import encode_speed, encode_vibration
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.sources import CAN_FD_FRAME, CAN_FRAME, JOINT_STATE, POINT_CLOUD

# ros2_socketcan message definitions (can_msgs from ros_canopen, FdFrame from ros2_socketcan).
FRAME_MSGDEF = ('std_msgs/Header header\nuint32 id\nbool is_rtr\nbool is_extended\n'
                'bool is_error\nuint8 dlc\nuint8[8] data\n')
FD_FRAME_MSGDEF = ('std_msgs/Header header\nuint32 id\nbool is_extended\nbool is_error\n'
                   'uint8 len\nuint8[] data\n')
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


def frame_typestore():
    """Return a ROS 2 Kilted typestore that also knows the ros2_socketcan frame types."""
    typestore = get_typestore(Stores.ROS2_KILTED)
    typestore.register(get_types_from_msg(FRAME_MSGDEF, CAN_FRAME))
    typestore.register(get_types_from_msg(FD_FRAME_MSGDEF, CAN_FD_FRAME))
    return typestore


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

    def _connection(self, topic, msgtype):
        key = (topic, msgtype)
        if key not in self._connections:
            self._connections[key] = self._writer.add_connection(
                self.namespace + topic, msgtype, typestore=self.typestore)
        return self._connections[key]

    def write(self, item):
        """Write one record or python-can Message at its own time stamp."""
        if isinstance(item, SpeedSample):
            stamp_ns = item.stamp_ns
            connection = self._connection('/speed', JOINT_STATE)
            data = serialize_message(encode_speed(item))
        elif isinstance(item, VibrationBlock):
            stamp_ns = item.stamp_ns
            connection = self._connection('/vibration', POINT_CLOUD)
            data = serialize_message(encode_vibration(item))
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
        return (self._connection(topic, msgtype),
                self.typestore.serialize_cdr(frame, msgtype))

    def close(self):
        """Finish the bag (index, metadata.yaml)."""
        self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
