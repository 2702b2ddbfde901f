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

This module holds the contract (names, types, QoS, table columns); the codecs
live in :mod:`~rotor_monitor.ros.encoding` (speed, vibration, alarms,
overall), :mod:`~rotor_monitor.ros.prediction_encoding` (model/*) and
:mod:`~rotor_monitor.ros.msg_definitions` (rosbags typestores), and are
importable from here too (``messages.decode_vibration``).
"""

from __future__ import annotations

import functools
import importlib
from typing import Any, TYPE_CHECKING

from rotor_model.errors import RotorModelError

if TYPE_CHECKING:  # the codecs, re-exported lazily by __getattr__ below
    from rotor_monitor.ros.encoding import *  # noqa: F401,F403
    from rotor_monitor.ros.msg_definitions import *  # noqa: F401,F403
    from rotor_monitor.ros.prediction_encoding import *  # noqa: F401,F403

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

# sensor_msgs/PointField.FLOAT32: decoding needs the constant, not the ROS package.
POINT_FIELD_FLOAT32 = 7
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

# The modules whose ``__all__`` names this module re-exports on first use (they import the
# constants above, so an eager import here would be circular).
CODEC_MODULES = ('rotor_monitor.ros.encoding', 'rotor_monitor.ros.prediction_encoding',
                 'rotor_monitor.ros.msg_definitions')


class MessageFormatError(RotorModelError):
    """A message does not follow the rotor_monitor topic contract (names topic and field)."""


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


@functools.cache
def _qos_profiles() -> dict[str, Any]:
    """Return the topic QoS profiles (rclpy ``QoSProfile``) by name; imports rclpy."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    def profile(depth: int, durability: DurabilityPolicy) -> QoSProfile:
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


def __getattr__(name: str) -> Any:
    """
    Resolve names defined elsewhere on first use (PEP 562), so importing needs no rclpy.

    The ``*_QOS`` profiles (rclpy), and the codecs of CODEC_MODULES
    (``messages.encode_speed`` is ``encoding.encode_speed``).
    """
    if name.endswith('_QOS') and name in _qos_profiles():
        return _qos_profiles()[name]
    if not name.startswith('_'):
        for module_name in CODEC_MODULES:
            module = importlib.import_module(module_name)
            if name in module.__all__:
                value = getattr(module, name)
                globals()[name] = value  # later look-ups skip this function
                return value
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
