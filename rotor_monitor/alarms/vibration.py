"""
Overall vibration of one sensor against ISO 20816-3 zone boundaries (mm/s RMS).

Default group 2, flexible support: zone B/C 4.5 mm/s alert, C/D 7.1 mm/s danger;
the setpoints are multiplied while the speed is inside a critical-speed margin.
"""
import math

import numpy as np
from rotor_monitor.alarms.common import fmt
from rotor_monitor.alarms.threshold import AlertDangerAlarm, SetpointConfig
from rotor_monitor.records import AlarmEvent, AlarmStatus, LEVEL_NAMES

# ISO 20816-3 group 2, flexible support: zone boundaries A/B, B/C, C/D in mm/s RMS.
ISO_20816_ZONES_MM_S = (2.3, 4.5, 7.1)


class VibrationLevelMonitor:
    """
    RMS velocity of one sensor against alert/danger setpoints (mm/s).

    The default setpoints are the ISO 20816-3 group 2 flexible-support
    zone boundaries B/C and C/D; ``passing_multiplier`` scales them while the
    speed is inside a critical-speed margin (an expected transient).
    """

    def __init__(self, sensor: str,
                 config: SetpointConfig = SetpointConfig(ISO_20816_ZONES_MM_S[1],
                                                         ISO_20816_ZONES_MM_S[2]),
                 passing_multiplier: float = 2.0) -> None:
        """Watch ``sensor`` with a SetpointConfig in mm/s RMS."""
        self.sensor = sensor
        self.source = f'vibration_level/{sensor}'
        self.alarm = AlertDangerAlarm(config)
        self.passing_multiplier = float(passing_multiplier)
        self.velocity_rms_mm_s = math.nan
        self.multiplier = 1.0

    def update(self, velocity_rms_mm_s: float, stamp_ns: int,
               passing: bool) -> list[AlarmEvent]:
        """Feed one overall level (mm/s RMS); return the level-change events."""
        before = self.alarm.level
        self.multiplier = self.passing_multiplier if passing else 1.0
        self.velocity_rms_mm_s = velocity_rms_mm_s
        level = self.alarm.update(velocity_rms_mm_s, stamp_ns, self.multiplier)
        if level == before:
            return []
        return [AlarmEvent(stamp_ns, self.source, level, 'level',
                           f'{self.sensor}: {LEVEL_NAMES[level]} '
                           f'at {velocity_rms_mm_s:.2f} mm/s RMS')]

    def status(self) -> AlarmStatus:
        """Return the 'vibration_level/<sensor>' AlarmStatus with the ISO 20816 zone."""
        v = self.velocity_rms_mm_s
        zone = 'ABCD'[int(np.searchsorted(ISO_20816_ZONES_MM_S, v, side='right'))] \
            if math.isfinite(v) else '-'
        c = self.alarm.config
        level = self.alarm.level
        message = (f'{v:.2f} mm/s RMS, zone {zone}' if math.isfinite(v) else 'no level yet')
        if self.multiplier != 1.0:
            message += f' (setpoints x{self.multiplier:g} while passing a critical speed)'
        return AlarmStatus(self.source, level, message, {
            'velocity_rms_mm_s': fmt(v, 3), 'zone': zone,
            'alert_mm_s': fmt(c.alert * self.multiplier, 2),
            'danger_mm_s': fmt(c.danger * self.multiplier, 2)})
