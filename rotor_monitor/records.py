"""
Plain records that travel between the ROS shells and the pure-Python cores.

No ROS import here: the cores (dsp, alarms, comparator, prediction) and the
offline replay use these records, and :mod:`rotor_monitor.ros.messages` converts
them to and from ROS messages. Time is integer nanoseconds of the message
stamps (never wall clock), so a bag replay reproduces the live history.
"""
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from rotor_model.results import CampbellResult, CriticalSpeed, Family, Whirl


class AlarmLevel(IntEnum):
    """
    Alarm level of a source, ordered by severity but STALE (no fresh data).

    The values are the ``diagnostic_msgs/DiagnosticStatus`` levels (bytes in rclpy, ints
    in rosbags); an IntEnum equals its int, so a level decoded from a message compares
    equal to these members and indexes ``LEVEL_NAMES``.
    """

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


OK = AlarmLevel.OK
WARN = AlarmLevel.WARN
ERROR = AlarmLevel.ERROR
STALE = AlarmLevel.STALE
LEVEL_NAMES: tuple[str, ...] = tuple(level.name for level in AlarmLevel)


@dataclass
class VibrationBlock:
    """
    One block of accelerometer samples.

    ``stamp_ns`` is the time of the first sample (ns); ``samples`` is a float32
    array (n_samples, n_channels) in m/s^2, column i belonging to
    ``channels[i]``; ``sample_rate_hz`` in Hz; ``frame_id`` names the sensor
    frame (without the sample-rate suffix of the wire format).
    """

    stamp_ns: int
    sample_rate_hz: float
    channels: tuple[str, ...]
    samples: np.ndarray
    frame_id: str = ''

    @property
    def duration_ns(self) -> int:
        """Block length in ns (n_samples / sample_rate)."""
        return int(round(self.samples.shape[0] * 1e9 / self.sample_rate_hz))


@dataclass
class SpeedSample:
    """
    Shaft speeds at one instant.

    ``names`` (n_shafts,) shaft names; ``velocity_rad_s`` float64 (n_shafts,)
    in rad/s; ``position_rad`` float64 (n_shafts,) shaft angle in rad (NaN for
    a shaft without an angle sensor) or None when no shaft has one.
    """

    stamp_ns: int
    names: tuple[str, ...]
    velocity_rad_s: np.ndarray
    position_rad: np.ndarray | None = None


@dataclass
class ModesAtSpeed:
    """
    Natural frequencies of the tracked modes at one running speed.

    Arrays have shape (n_modes,): ``mode_index`` tracked-mode index,
    ``frequency_hz`` natural frequency (Hz), ``damping_ratio`` (-); ``family``
    and ``whirl`` (n_modes,) tuples of the rotor_model.results ``Family`` / ``Whirl``
    names.
    """

    speed_rpm: float
    mode_index: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    family: tuple[Family, ...]
    whirl: tuple[Whirl, ...]


@dataclass
class Prediction:
    """
    What the model node publishes and the comparator compares against.

    ``critical_speeds`` list of rotor_model.results.CriticalSpeed; ``campbell``
    a rotor_model.results.CampbellResult (its ``critical_speeds`` may be
    empty; this record's list is authoritative); ``rig`` the rig name;
    ``config_sha256`` the SHA-256 (hex) of the config file ('' unknown).
    """

    critical_speeds: list[CriticalSpeed]
    campbell: CampbellResult
    rig: str = ''
    config_sha256: str = ''


@dataclass
class AlarmStatus:
    """
    State of one alarm source, as an operator reads it.

    ``source`` e.g. 'critical_speed', 'vibration_level/de_y'; ``level`` one
    of OK, WARN, ERROR, STALE; ``values`` ordered str -> str key/values with
    units in the key names.
    """

    source: str
    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


@dataclass
class AlarmEvent:
    """
    One entry of the alarm log: a level change or a recognised event.

    ``kind`` is 'level' for a state change or e.g. 'critical_pass'; the
    ``message`` says what happened in operator words.
    """

    stamp_ns: int
    source: str
    level: int
    kind: str
    message: str


@dataclass
class OverallLevel:
    """
    Low-rate overall vibration of one sensor over one analysis window.

    ``velocity_rms_mm_s`` RMS velocity in the ISO 20816 band (mm/s),
    ``acceleration_rms_m_s2`` RMS acceleration in the band (m/s^2),
    ``amplitude_1x_mm_s`` 1x velocity amplitude (mm/s peak) and
    ``phase_1x_deg`` its phase against the shaft angle (deg, NaN without
    an angle), ``speed_rpm`` the reference speed at ``stamp_ns`` (the
    window centre), ``level`` the sensor's vibration-level alarm state.
    The RMS values come from the averaged PSD (last ``averages`` segments).
    """

    sensor: str
    stamp_ns: int
    velocity_rms_mm_s: float
    acceleration_rms_m_s2: float
    amplitude_1x_mm_s: float
    phase_1x_deg: float
    speed_rpm: float
    level: int = OK
