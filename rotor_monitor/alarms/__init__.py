"""
Alarms: one monitor per concern, each a pure state machine over speed and vibration (no ROS).

Every monitor takes message time stamps (integer ns), never the wall clock, so
replaying a bag reproduces the live alarm history exactly. Levels are
:class:`rotor_monitor.records.AlarmLevel` OK / WARN / ERROR / STALE (alert = WARN,
danger = ERROR).

* :class:`AlertDangerAlarm` (``threshold``) - two setpoints, hysteresis, on/off delays.
* :class:`CriticalSpeedMonitor` (``critical_speed``) - running speed against each
  predicted critical speed and its API 684 separation margin (:func:`separation_pct`);
  :class:`SpeedRate` (``speed_rate``) tells a dwell from a pass.
* :class:`VibrationLevelMonitor` (``vibration``) - RMS velocity per sensor against
  the ISO 20816-3 zone boundaries, setpoints multiplied while passing a critical.
* :class:`ModelDriftMonitor` (``model_drift``) - measured resonance peaks against
  the predicted natural frequencies at the running speed.
* :class:`SensorHealthMonitor` (``sensor_health``) - stale data, NaN/inf, clipped,
  flat-lined blocks, sample gaps and time going backwards; counted, never raised.
* :class:`FirstOut` (``first_out``) - which source alarmed first since all were OK.

The public names are re-exported here; import them from ``rotor_monitor.alarms``.
"""
from rotor_monitor.alarms.critical_speed import (
    CriticalSpeedConfig,
    CriticalSpeedMonitor,
    separation_pct,
)
from rotor_monitor.alarms.first_out import FirstOut
from rotor_monitor.alarms.model_drift import ModelDriftConfig, ModelDriftMonitor
from rotor_monitor.alarms.sensor_health import (
    BlockCheck,
    SensorHealthConfig,
    SensorHealthMonitor,
)
from rotor_monitor.alarms.speed_rate import SpeedRate
from rotor_monitor.alarms.threshold import AlertDangerAlarm, SetpointConfig
from rotor_monitor.alarms.vibration import ISO_20816_ZONES_MM_S, VibrationLevelMonitor

__all__ = [
    'AlertDangerAlarm', 'BlockCheck', 'CriticalSpeedConfig', 'CriticalSpeedMonitor',
    'FirstOut', 'ISO_20816_ZONES_MM_S', 'ModelDriftConfig', 'ModelDriftMonitor',
    'SensorHealthConfig', 'SensorHealthMonitor', 'separation_pct', 'SetpointConfig',
    'SpeedRate', 'VibrationLevelMonitor']
