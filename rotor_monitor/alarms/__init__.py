"""
Alarms: one monitor per concern, each a pure state machine over speed and vibration.

The public names are re-exported here; import them from ``rotor_monitor.alarms``.
"""
from rotor_monitor.alarms.monitors import (
    AlertDangerAlarm,
    CriticalSpeedConfig,
    CriticalSpeedMonitor,
    FirstOut,
    ISO_20816_ZONES_MM_S,
    ModelDriftConfig,
    ModelDriftMonitor,
    SensorHealthConfig,
    SensorHealthMonitor,
    separation_pct,
    SetpointConfig,
    SpeedRate,
    VibrationLevelMonitor,
)

__all__ = [
    'AlertDangerAlarm', 'CriticalSpeedConfig', 'CriticalSpeedMonitor', 'FirstOut',
    'ISO_20816_ZONES_MM_S', 'ModelDriftConfig', 'ModelDriftMonitor', 'SensorHealthConfig',
    'SensorHealthMonitor', 'separation_pct', 'SetpointConfig', 'SpeedRate',
    'VibrationLevelMonitor']
