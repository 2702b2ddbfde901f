"""
Where the ingest gets its data: one source interface, several implementations.

Modelled on python-can's ``BusABC``: ``recv(timeout)`` returns the next item
or None when nothing arrived within ``timeout`` seconds; ``finished`` tells
a replay that has delivered everything; ``shutdown()`` releases it; a source
is a context manager and an iterator. An item is a python-can ``Message``
(to be decoded through the DBC) or, from a bag of our own topics, an
already decoded :class:`~rotor_monitor.records.SpeedSample` /
:class:`~rotor_monitor.records.VibrationBlock`.

* :class:`BusSource` - a live python-can bus from parameters (socketcan on a
  rig, virtual for tests and the demo, vendor interfaces, bitrate / CAN FD).
* :class:`LogSource` - CAN log files through python-can's readers (candump
  ``.log``, Vector ``.asc`` / ``.blf``, PEAK ``.trc``, ``.csv``, ``.mf4``,
  each also gzipped: ``.asc.gz``, ``.blf.gz``, ``.log.gz``, ``.trc.gz``).
* :class:`BagSource` - rosbag2 bags of every version (``.db3`` and
  ``.mcap``, a bag directory or the storage file) holding our
  ``speed``/``vibration`` topics or raw ros2_socketcan frames
  (``can_msgs/msg/Frame``, ``ros2_socketcan_msgs/msg/FdFrame``),
  deserialised with the message definitions stored in the bag, or with the
  ROS 2 default types when the bag stores none. Other topics (service
  events included) are never deserialised, only counted as ignored.

Replays run at the recorded timing (``rate`` 1.0), faster or slower
(``rate`` 2.0, 0.5) or as fast as possible (``rate`` 0). A damaged replay
file delivers everything up to the damage and then raises
:class:`SourceError` naming the file and the offset. What a replay skipped
is counted by kind in ``faults`` (first case of each in ``first_fault``),
and :meth:`Source.report` / :meth:`Source.contents` say what the recording
held, for the replay summary and for the one-line error of a recording
that gives no usable data.

The interface is in :mod:`~rotor_monitor.ingest.source_base`, the CAN
sources in :mod:`~rotor_monitor.ingest.can_sources`, the bag source in
:mod:`~rotor_monitor.ingest.bag_source` (its message types in
:mod:`~rotor_monitor.ingest.bag_types`); every name importers use is
importable from here.
"""
from __future__ import annotations

import os
from typing import Any

from rotor_monitor.ingest.bag_source import BAG_SUFFIXES, BagSource
from rotor_monitor.ingest.bag_types import (
    CAN_FD_FRAME,
    CAN_FRAME,
    FRAME_TYPES,
    frame_typestore,
    is_service_event,
    JOINT_STATE,
    POINT_CLOUD,
    VIBRATION_TYPES,
)
from rotor_monitor.ingest.can_sources import (
    BusSource,
    frame_id_text,
    frame_kind,
    FrameTally,
    log_suffix,
    LOG_SUFFIXES,
    LogSource,
)
from rotor_monitor.ingest.source_base import (
    MAX_LISTED,
    ReplaySource,
    Source,
    SourceError,
    SourceItem,
)
from rotor_monitor.ros.messages import TOPIC_SPEED, TOPIC_VIBRATION

__all__ = [
    'BAG_SUFFIXES', 'BagSource', 'BusSource', 'CAN_FD_FRAME', 'CAN_FRAME', 'FRAME_TYPES',
    'FrameTally', 'JOINT_STATE', 'LOG_SUFFIXES', 'LogSource', 'MAX_LISTED', 'POINT_CLOUD',
    'ReplaySource', 'SOURCE_KINDS', 'Source', 'SourceError', 'SourceItem', 'VIBRATION_TYPES',
    'frame_id_text', 'frame_kind', 'frame_typestore', 'is_service_event', 'log_suffix',
    'open_source',
]

# The kinds open_source opens; 'auto' picks one from the path.
SOURCE_KINDS = ('bus', 'log', 'bag', 'auto')


def open_source(kind: str, path: str | os.PathLike = '', rate: float = 1.0,
                interface: str = 'virtual', channel: str = 'rig', bitrate: int | None = None,
                fd: bool = False, data_bitrate: int | None = None,
                speed_topic: str = TOPIC_SPEED, vibration_topic: str = TOPIC_VIBRATION,
                **options: Any) -> Source:
    """
    Open a source by kind: 'bus', 'log', 'bag', or 'auto' (from ``path``'s suffix).

    ``auto`` is 'log' for a CAN log suffix (:func:`log_suffix`), 'bag' for any
    other path, 'bus' without one. ``rate`` paces a replay (1.0 recorded
    timing, 0 as fast as possible); ``interface`` ... ``options`` configure a
    bus (:class:`BusSource`), the topics a bag (:class:`BagSource`). Raises
    SourceError (or can.CanInitializationError for a bus) with the reason.
    """
    if kind == 'auto':
        kind = 'log' if log_suffix(path) else 'bag' if path else 'bus'
    if kind == 'bus':
        return BusSource(interface, channel, bitrate, fd, data_bitrate, **options)
    if kind == 'log':
        return LogSource(path, rate)
    if kind == 'bag':
        return BagSource(path, rate, speed_topic, vibration_topic)
    raise SourceError(f'source {kind!r}: allowed {", ".join(SOURCE_KINDS)}')
