"""Measured resonance peaks against the predicted natural frequencies at the running speed."""
from collections import deque
from dataclasses import dataclass
import math
import statistics

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.pairing import pair, separation_tolerance_pct
from rotor_monitor.alarms.common import fmt
from rotor_monitor.alarms.threshold import AlertDangerAlarm, SetpointConfig
from rotor_monitor.records import AlarmEvent, AlarmLevel, AlarmStatus, ModesAtSpeed, OK, WARN


@dataclass(frozen=True, kw_only=True)
class ModelDriftConfig:
    """
    Model drift settings (keywords only).

    Measured peaks pair with the predicted natural frequencies through the
    shared :func:`rotor_model.pairing.pair`: one peak per mode and one mode
    per peak, modes inside the spectrum's band only, within the mode's own
    tolerance (half its separation from the neighbouring modes, at most
    ``search_pct``, :func:`rotor_model.pairing.separation_tolerance_pct`).
    A paired peak further than ``tolerance_pct`` for ``on_delay_s`` raises
    WARN; a mode without a peak is not judged. Peaks within
    ``order_exclusion_pct`` of an order line are forced response, not
    resonance, and are ignored. The measured frequency is the median of the
    last ``averages`` matched peaks (a resonance peak in a running spectrum
    jitters by about a bin).
    """

    tolerance_pct: float = 5.0
    averages: int = 8
    search_pct: float = 25.0
    order_exclusion_pct: float = 2.0
    on_delay_s: float = 10.0
    off_delay_s: float = 5.0


@dataclass
class _ModeDrift:
    """
    One tracked mode's drift alarm and its latest match (Hz, %).

    ``index`` the tracked-mode index; ``peaks_hz`` the last matched peaks
    (their median is ``measured_hz``); ``error_pct`` measured against
    ``predicted_hz``, positive when the rig resonates above the prediction.
    """

    index: int
    alarm: AlertDangerAlarm
    peaks_hz: deque[float]
    family: str = ''
    whirl: str = ''
    predicted_hz: float = math.nan
    measured_hz: float = math.nan
    error_pct: float = math.nan

    def describe(self) -> str:
        """Return 'mode i (family whirl) predicted .. Hz, measured .. Hz (error %)'."""
        return (f'mode {self.index} ({self.family} {self.whirl}) predicted '
                f'{self.predicted_hz:.1f} Hz, measured {self.measured_hz:.1f} Hz '
                f'({self.error_pct:+.1f} %)')


class ModelDriftMonitor:
    """Measured resonance peaks against the predicted natural frequencies at the running speed."""

    SOURCE = 'model_drift'

    def __init__(self, config: ModelDriftConfig = ModelDriftConfig()) -> None:
        """Start with no modes."""
        self.config = config
        self._setpoints = SetpointConfig(config.tolerance_pct, math.inf, hysteresis=0.2,
                                         on_delay_s=config.on_delay_s,
                                         off_delay_s=config.off_delay_s)
        self._modes: dict[int, _ModeDrift] = {}
        # The mode alarms change only in update(): their worst level is kept, not re-scanned.
        self._level = OK

    def update(self, stamp_ns: int, peaks_hz: ArrayLike, modes: ModesAtSpeed,
               order_hz: ArrayLike,
               band_hz: tuple[float, float] | None = None) -> list[AlarmEvent]:
        """
        Compare one spectrum's peaks with the modes; return level-change events.

        ``peaks_hz`` (k,) measured peak frequencies; ``modes`` a ModesAtSpeed;
        ``order_hz`` (n_orders,) order-line frequencies at the running speed;
        ``band_hz`` (low, high) band the peaks were searched in (modes
        outside it cannot be seen and are not paired). Peaks and modes pair
        one-to-one (see :class:`ModelDriftConfig`).
        """
        cfg = self.config
        events: list[AlarmEvent] = []
        # Python floats: a spectrum has a few peaks, a few order lines and modes, and almost
        # none can pair; numpy's per-call cost on such arrays is most of the work.
        orders = [o for o in np.asarray(order_hz, dtype=np.float64).ravel().tolist() if o != 0]
        limit = cfg.order_exclusion_pct
        kept = []  # positive peaks not within order_exclusion_pct of an order line
        for p in np.asarray(peaks_hz, dtype=np.float64).ravel().tolist():
            if p > 0:
                for o in orders:
                    if abs(p / o - 1.0) * 100.0 <= limit:
                        break
                else:
                    kept.append(p)
        f_pred = np.asarray(modes.frequency_hz, dtype=np.float64)
        if not self._may_pair(kept, f_pred.tolist(), band_hz):
            return events
        peaks = np.array(kept)
        valid = np.flatnonzero(f_pred > 0)
        pairing = pair(peaks, f_pred[valid],
                       separation_tolerance_pct(f_pred[valid], cfg.search_pct),
                       band_hz=band_hz)
        for found in pairing.pairs:
            m = int(valid[found.predicted])
            index = int(modes.mode_index[m])
            mode = self._modes.get(index)
            if mode is None:
                mode = self._modes[index] = _ModeDrift(
                    index, AlertDangerAlarm(self._setpoints), deque(maxlen=cfg.averages))
            mode.peaks_hz.append(float(peaks[found.measured]))
            mode.family, mode.whirl = modes.family[m], modes.whirl[m]
            mode.predicted_hz = float(f_pred[m])
            mode.measured_hz = float(statistics.median(mode.peaks_hz))  # np.median: 20x on 8
            mode.error_pct = (mode.measured_hz / mode.predicted_hz - 1.0) * 100.0
            before = mode.alarm.level
            mode.alarm.update(abs(mode.error_pct), stamp_ns)
            if mode.alarm.level != before:
                events.append(AlarmEvent(stamp_ns, self.SOURCE, mode.alarm.level, 'level',
                                         mode.describe()))
        self._level = WARN if any(m.alarm.level > OK for m in self._modes.values()) else OK
        return events

    def _may_pair(self, peaks_hz: list[float], predicted_hz: list[float],
                  band_hz: tuple[float, float] | None) -> bool:
        """
        Return False when no peak (Hz, > 0) lies within ``search_pct`` of an in-band mode (Hz).

        No mode's tolerance exceeds ``search_pct``, so then nothing pairs:
        most spectra (forced response, noise) are let go without the
        one-to-one assignment. Modes not above 0 Hz never pair.
        """
        lo, hi = (0.0, math.inf) if band_hz is None else band_hz
        # |log(f / p)| <= log1p(search_pct / 100) as rotor_model.pairing.pair measures it,
        # as a ratio; a hair of slack so that the last bit of a log never decides.
        reach = math.exp(math.log1p(self.config.search_pct / 100.0) * (1 + 1e-9))
        for f in predicted_hz:
            if f > 0 and lo <= f <= hi:
                for p in peaks_hz:
                    if f <= p * reach and p <= f * reach:
                        return True
        return False

    @property
    def level(self) -> AlarmLevel:
        """WARN while any mode has drifted, else OK."""
        return self._level

    def status(self) -> AlarmStatus:
        """Return the 'model_drift' AlarmStatus naming every drifted mode and its error."""
        modes = [self._modes[i] for i in sorted(self._modes)]
        values = {}
        for mode in modes:
            values[f'mode_{mode.index}_predicted_hz'] = fmt(mode.predicted_hz, 2)
            values[f'mode_{mode.index}_measured_hz'] = fmt(mode.measured_hz, 2)
            values[f'mode_{mode.index}_error_pct'] = fmt(mode.error_pct, 1)
        drifted = [mode for mode in modes if mode.alarm.level > OK]
        if drifted:
            message = '; '.join(mode.describe() for mode in drifted)
        else:
            message = f'{len(modes)} modes matched within {self.config.tolerance_pct:g} %'
        return AlarmStatus(self.SOURCE, WARN if drifted else OK, message, values)
