"""
What the live comparator core gives per call (:class:`ComparatorOutput`), no ROS.

Alarm events for the log, and for the views the spectra, overall levels,
order tracks (:class:`OrderFrame`) and resonance-candidate peaks
(:class:`PeakFrame`) of the segments a call analysed; see
:class:`~rotor_monitor.analysis.comparator.Comparator`.
"""
from dataclasses import dataclass, field

import numpy as np
from rotor_monitor.analysis.dsp import SpectrumFrame
from rotor_monitor.records import AlarmEvent, OverallLevel


@dataclass
class OrderFrame:
    """
    Order tracks of one spectrum segment.

    ``orders`` (n_orders,); ``amplitude`` (n_orders, n_channels) peak
    acceleration m/s^2; ``phase_deg`` same shape, against the shaft angle
    (NaN without a measured angle); ``speed_rpm`` reference speed.
    """

    stamp_ns: int
    speed_rpm: float
    orders: np.ndarray
    amplitude: np.ndarray
    phase_deg: np.ndarray


@dataclass
class PeakFrame:
    """Measured resonance-candidate peaks of one segment: ``freqs_hz`` (k,), at ``speed_rpm``."""

    stamp_ns: int
    speed_rpm: float
    freqs_hz: np.ndarray


@dataclass
class ComparatorOutput:
    """
    What one call produced: alarm log entries and data for the views.

    ``rejected`` '' or why the record was not used (a StampWindow kind,
    the SensorHealthMonitor's 'time_backwards', 'nonfinite', 'implausible',
    'malformed', or 'channel_limit': more than MAX_CHANNELS channel names).
    """

    events: list[AlarmEvent] = field(default_factory=list)
    spectra: list[SpectrumFrame] = field(default_factory=list)
    overall: list[list[OverallLevel]] = field(default_factory=list)
    orders: list[OrderFrame] = field(default_factory=list)
    peaks: list[PeakFrame] = field(default_factory=list)
    channels: tuple[str, ...] = ()
    rejected: str = ''
