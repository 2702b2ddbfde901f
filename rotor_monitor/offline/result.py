"""
What a replay found (:class:`ReplayResult`), for the report and summary.json.

Built with keywords only, once, at the end of :func:`rotor_monitor.offline.replay.replay`.
"""
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
from rotor_model.units import NS
from rotor_monitor.analysis.order_store import OrderSpectrumStore, OrderTrackStore, SpeedBins
from rotor_monitor.analysis.resonance import MeasuredResonance
from rotor_monitor.analysis.resonance_pairing import CriticalSpeedComparison
from rotor_monitor.offline.series import Cascade, Coverage, DecimatedSeries
from rotor_monitor.records import AlarmEvent, AlarmStatus, Prediction


def time_in_band(speed_bins: SpeedBins, time_at_speed_s: np.ndarray, low_rpm: float,
                 high_rpm: float) -> float:
    """Return the time (s) in ``time_at_speed_s`` (n_bins,) of the bins centred in [low, high]."""
    centres = speed_bins.centres_rpm
    return float(time_at_speed_s[(centres >= low_rpm) & (centres <= high_rpm)].sum())


@dataclass(frozen=True, kw_only=True)
class ReplayResult:
    """
    Everything a replay found.

    ``prediction`` the Prediction used (covering every speed the run
    reached); ``resonances`` MeasuredResonance list; ``comparisons``
    CriticalSpeedComparison list; ``unpaired`` measured resonances no
    prediction explains; ``events`` AlarmEvent list; ``statuses`` the final
    AlarmStatus list; ``store`` / ``order_map`` the OrderTrackStore and
    OrderSpectrumStore (``order_map`` None without vibration); ``cascade``;
    ``speed`` and ``overall`` DecimatedSeries (rpm; velocity RMS mm/s per
    channel of ``channels``); ``time_at_speed_s`` (n_bins,) over
    ``speed_bins``; ``coverage``; ``provenance`` dict; ``counters`` dict of
    counts; ``measured_range_rpm`` (min, max) of the reference speed, (0, 0)
    without speed; ``wall_s`` run time (s).
    """

    prediction: Prediction
    resonances: list[MeasuredResonance]
    comparisons: list[CriticalSpeedComparison]
    unpaired: list[MeasuredResonance]
    events: list[AlarmEvent]
    statuses: list[AlarmStatus]
    store: OrderTrackStore
    order_map: Optional[OrderSpectrumStore]
    cascade: Cascade
    speed: DecimatedSeries
    overall: DecimatedSeries
    channels: tuple[str, ...]
    speed_bins: SpeedBins
    time_at_speed_s: np.ndarray
    coverage: Coverage
    provenance: dict[str, Any]
    counters: dict[str, Any]
    measured_range_rpm: tuple[float, float]
    wall_s: float

    @property
    def duration_s(self) -> float:
        """Return the time span (s) of the data that was read."""
        c = self.coverage
        if c.first_ns is None or c.last_ns is None:
            return 0.0
        return (c.last_ns - c.first_ns) / NS

    def time_between(self, low_rpm: float, high_rpm: float) -> float:
        """Return the time (s) the reference speed spent in [low_rpm, high_rpm]."""
        return time_in_band(self.speed_bins, self.time_at_speed_s, low_rpm, high_rpm)
