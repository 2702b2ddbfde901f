"""
Measured resonances paired with the predicted critical speeds (no ROS).

:func:`compare` pairs the resonances of
:func:`rotor_monitor.analysis.resonance.identify` with the predicted
critical speeds through the shared :func:`rotor_model.pairing.pair` (one
resonance per critical, the same order, within the tolerance: the smaller of
``search_pct`` and the critical's own API 684 separation margin) and gives
the model error, the predicted and measured AF and the API 684 separation
margins of the measured criticals; every other resonance is listed with its
nearest prediction. :func:`calibration_document` writes the pairs for
``rotor-model calibrate --measured``; :func:`prediction_covering` extends
the prediction to the speeds a run reached.
"""
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
import math
from typing import Any, NotRequired, TypedDict

import numpy as np
from rotor_model import api684
from rotor_model.config import RigConfig
from rotor_model.pairing import pair
from rotor_model.results import CriticalSpeed
from rotor_monitor.analysis.resonance import json_float, MeasuredResonance, ResonanceConfig
from rotor_monitor.records import Prediction


class CalibrationEntry(TypedDict):
    """
    One measured natural frequency of :func:`calibration_document` (one predicted mode).

    ``frequency_hz`` measured, ``model_hz`` predicted (Hz), ``orders`` and
    ``rpm`` the crossings it was measured at, ``family`` omitted for rigid.
    """

    frequency_hz: float
    model_hz: float
    mode_index: int
    orders: list[float]
    rpm: list[float]
    amplification_factor: float | None
    family: NotRequired[str]


class UnpairedResonance(TypedDict):
    """A measured resonance no predicted critical was paired with, and its nearest one."""

    frequency_hz: float
    order: float
    rpm: float
    reason: str
    nearest_mode_index: int | None
    nearest_rpm: float | None


class CalibrationDocument(TypedDict):
    """The measured-frequencies document ``rotor-model calibrate --measured`` reads."""

    speed_rpm: float
    measured: list[CalibrationEntry]
    unmatched: NotRequired[list[UnpairedResonance]]
    rig: NotRequired[str]
    source: NotRequired[str]


@dataclass
class CriticalSpeedComparison:
    """
    One predicted critical speed against its measured resonance.

    ``status`` 'matched', 'not reached' (outside the measured speed range)
    or 'not observed'; ``error_pct`` model error 100 (predicted - measured)
    / measured; margins (API 684) of the measured critical against the
    operating range, the required one from the measured AF;
    ``time_within_margin_s`` how long the run stayed inside that margin.
    """

    predicted: CriticalSpeed
    measured: MeasuredResonance | None
    status: str
    error_pct: float = math.nan
    required_margin_pct: float = math.nan
    actual_margin_pct: float = math.nan
    time_within_margin_s: float = math.nan

    @property
    def margin_ok(self) -> bool | None:
        """Return True when the measured critical keeps its API 684 separation margin."""
        return bool(self.actual_margin_pct >= self.required_margin_pct) \
            if math.isfinite(self.actual_margin_pct) else None

    def as_dict(self) -> dict[str, Any]:
        """Return the JSON record of summary.json."""
        p, m = self.predicted, self.measured
        return {
            'status': self.status, 'order': p.order, 'mode_index': p.mode_index,
            'family': p.family, 'whirl': p.whirl,
            'predicted_rpm': p.rpm, 'predicted_frequency_hz': p.frequency_hz,
            'predicted_af': json_float(p.amplification_factor),
            'measured_rpm': m.rpm if m else None,
            'measured_frequency_hz': m.frequency_hz if m else None,
            'measured_af': json_float(m.amplification_factor) if m else None,
            'error_pct': json_float(self.error_pct),
            'required_margin_pct': json_float(self.required_margin_pct),
            'actual_margin_pct': json_float(self.actual_margin_pct),
            'margin_ok': self.margin_ok,
            'time_within_margin_s': json_float(self.time_within_margin_s),
        }


def search_tolerance_pct(critical_speeds: Sequence[CriticalSpeed],
                         search_pct: float) -> np.ndarray:
    """
    Return the pairing tolerance (%) of each predicted critical speed, (n,).

    ``search_pct`` capped by the critical's own API 684 required separation
    margin (a resonance farther away than that margin is not that critical:
    the margin is what the model is trusted to). A critically damped mode
    (no margin required) keeps ``search_pct``.
    """
    margins = np.array([c.required_margin_pct for c in critical_speeds], dtype=float)
    capped = np.where(np.isfinite(margins) & (margins > 0), margins, search_pct)
    return np.minimum(capped, search_pct)


def compare(measured: Sequence[MeasuredResonance], critical_speeds: Sequence[CriticalSpeed],
            operating_range_rpm: tuple[float, float], measured_range_rpm: tuple[float, float],
            config: ResonanceConfig = ResonanceConfig(),
            time_at_speed: Callable[[float, float], float] | None = None,
            ) -> tuple[list[CriticalSpeedComparison], list[MeasuredResonance]]:
    """
    Pair measured resonances with predicted critical speeds of the same order.

    ``measured`` MeasuredResonance list; ``critical_speeds`` list of
    rotor_model.results.CriticalSpeed; ``operating_range_rpm`` (min, max);
    ``measured_range_rpm`` (low, high) speeds the run covered;
    ``time_at_speed`` optional callable(low_rpm, high_rpm) -> seconds the run
    spent in that band. Returns (CriticalSpeedComparison list in predicted
    order, unpaired MeasuredResonance list, each with its nearest prediction
    of the same order and the reason it is unpaired). A resonance that no
    critical of its order explains, at the speed of another order's paired
    resonance (within ``merge_pct``), is that one's leakage: its
    ``unmatched_reason`` says so and it is not returned as unpaired.
    """
    op_min, op_max = operating_range_rpm
    pairing = pair([m.rpm for m in measured], [c.rpm for c in critical_speeds],
                   search_tolerance_pct(critical_speeds, config.search_pct),
                   measured_group=[float(m.order) for m in measured],
                   predicted_group=[float(c.order) for c in critical_speeds])
    pairs = {p.predicted: p.measured for p in pairing.pairs}
    leakage = set()
    for lost in pairing.unmatched:
        m = measured[lost.measured]
        m.nearest = None if lost.nearest is None else critical_speeds[lost.nearest]
        m.nearest_error_pct, m.unmatched_reason = lost.error_pct, lost.reason
        source = _leakage_source(m, [measured[j] for j in pairs.values()], config.merge_pct)
        if source is not None and 'pairs better' not in lost.reason:
            leakage.add(lost.measured)
            m.unmatched_reason = (f'leakage of the {source.order:g}x resonance at '
                                  f'{source.rpm:.0f} rpm ({lost.reason})')
    rows = []
    low, high = measured_range_rpm
    for i, crit in enumerate(critical_speeds):
        if i not in pairs:
            reached = low <= crit.rpm <= high
            rows.append(CriticalSpeedComparison(crit, None,
                                                'not observed' if reached else 'not reached'))
            continue
        m = measured[pairs[i]]
        af = m.amplification_factor if math.isfinite(m.amplification_factor) \
            else crit.amplification_factor
        required = api684.required_margin_pct(af, m.rpm, op_min, op_max)
        dwell = math.nan
        if time_at_speed is not None:
            dwell = time_at_speed(m.rpm * (1 - required / 100.0), m.rpm * (1 + required / 100.0))
        rows.append(CriticalSpeedComparison(
            crit, m, 'matched', 100.0 * (crit.rpm - m.rpm) / m.rpm, required,
            api684.actual_margin_pct(m.rpm, op_min, op_max), dwell))
    used = set(pairs.values()) | leakage
    return rows, [m for j, m in enumerate(measured) if j not in used]


def _leakage_source(resonance: MeasuredResonance, paired: list[MeasuredResonance],
                    merge_pct: float) -> MeasuredResonance | None:
    """
    Return the paired resonance of another order at the same speed, or None.

    A resonance no critical of its own order explains, at the speed where
    another order's resonance is paired with its critical, is that
    resonance's response leaking into this order's track.
    """
    for other in paired:
        if other.order != resonance.order and \
                abs(other.rpm / resonance.rpm - 1.0) * 100.0 <= merge_pct:
            return other
    return None


def calibration_document(measured: Iterable[MeasuredResonance],
                         comparisons: Sequence[CriticalSpeedComparison] = (), rig: str = '',
                         source: str = '') -> CalibrationDocument:
    """
    Return the measured-frequencies document ``rotor-model calibrate --measured`` reads.

    ``{speed_rpm, measured: [{frequency_hz, model_hz, mode_index, family?,
    orders, rpm, amplification_factor}], unmatched: [...]}``. Only resonances
    :func:`compare` paired with a predicted critical (``comparisons``,
    CriticalSpeedComparison list) are fitted, one entry per predicted mode:
    the same mode crossed by several orders is averaged, ``model_hz`` the
    mean predicted natural frequency at those crossings (calibrate pairs each
    entry with that mode, not with whatever mode is nearest), ``family`` the
    mode's (omitted for rigid). ``unmatched`` lists the other resonances
    (``measured``, MeasuredResonance list) with their nearest prediction; the
    calibration never reads them. ``speed_rpm`` the median paired critical
    speed (the calibration solves the model there).
    """
    by_mode: dict[int, list[CriticalSpeedComparison]] = {}
    for c in comparisons:
        if c.measured is not None:
            by_mode.setdefault(c.predicted.mode_index, []).append(c)
    entries: list[CalibrationEntry] = []
    for index, rows in by_mode.items():
        found = [c.measured for c in rows if c.measured is not None]
        afs = [m.amplification_factor for m in found if math.isfinite(m.amplification_factor)]
        entry: CalibrationEntry = {
            'frequency_hz': float(np.mean([m.frequency_hz for m in found])),
            'model_hz': float(np.mean([c.predicted.frequency_hz for c in rows])),
            'mode_index': int(index),
            'orders': [float(m.order) for m in found],
            'rpm': [float(m.rpm) for m in found],
            'amplification_factor': float(np.mean(afs)) if afs else None}
        if rows[0].predicted.family != 'rigid':
            entry['family'] = rows[0].predicted.family
        entries.append(entry)
    entries.sort(key=lambda e: e['frequency_hz'])
    paired = {id(c.measured) for c in comparisons if c.measured is not None}
    unmatched: list[UnpairedResonance] = []
    for m in measured:
        if id(m) in paired:
            continue
        near = m.nearest
        unmatched.append({'frequency_hz': float(m.frequency_hz), 'order': float(m.order),
                          'rpm': float(m.rpm), 'reason': m.unmatched_reason or 'not paired',
                          'nearest_mode_index': None if near is None else int(near.mode_index),
                          'nearest_rpm': None if near is None else float(near.rpm)})
    rpms = [rpm for e in entries for rpm in e['rpm']]
    doc: CalibrationDocument = {'speed_rpm': float(np.median(rpms)) if rpms else 0.0,
                                'measured': entries}
    if unmatched:
        doc['unmatched'] = unmatched
    if rig:
        doc['rig'] = rig
    if source:
        doc['source'] = source
    return doc


def prediction_covering(prediction: Prediction, rig: RigConfig,
                        speed_range_rpm: tuple[float, float], n_modes: int) -> Prediction:
    """
    Return a Prediction whose Campbell grid covers the speeds a run reached.

    ``prediction`` the Prediction the run was monitored with; ``rig`` its
    RigConfig; ``speed_range_rpm`` (low, high) reference-shaft rpm the run
    covered; ``n_modes`` tracked modes at the least. A resonance above the
    grid, or above the highest tracked mode, has no predicted critical to
    pair with: when the run went above the grid, or its highest order at
    its top speed above the tracked modes, the Campbell diagram is solved
    again from 0 to 10 % above the larger of the run's top speed and the
    grid's, with no coarser a speed step and as many modes as reach 10 %
    above the highest order's frequency at the run's top speed; otherwise
    ``prediction`` itself is returned. The
    new one passes the model/* message codecs like the live one, and is kept
    in the on-disk prediction cache
    (:func:`~rotor_monitor.analysis.prediction_cache.cached_prediction`).
    """
    from rotor_monitor.analysis.prediction_cache import cached_prediction, rig_sha256
    camp = prediction.campbell
    grid = np.asarray(camp.speeds_rpm, dtype=float)
    top, high = float(np.max(grid)), float(speed_range_rpm[1])
    need_hz = 1.1 * max(camp.orders, default=1.0) * high / 60.0
    tracked_hz = max((float(np.min(m.frequency_hz)) for m in camp.modes), default=0.0)
    if not high > top and tracked_hz >= need_hz:
        return prediction
    # Everything _covering_solve reads: the cache's question.
    parts = {'kind': 'covering', 'rig_sha256': rig_sha256(rig), 'n_modes': int(n_modes),
             'run_top_rpm': high, 'grid_rpm': grid.tolist(),
             'orders': [float(o) for o in camp.orders], 'tracked_modes': len(camp.modes)}
    return cached_prediction(parts, lambda: _covering_solve(
        rig, grid, high, need_hz, max(int(n_modes), len(camp.modes)), int(n_modes)))[0]


def _covering_solve(rig: RigConfig, grid: np.ndarray, high: float, need_hz: float,
                    count: int, n_modes: int) -> Prediction:
    """Solve the covering Prediction of :func:`prediction_covering` (``count`` modes first)."""
    from rotor_model.assembly import build_model
    from rotor_model.modal import modes
    from rotor_model.units import RPM_PER_RAD_S
    from rotor_monitor.analysis.prediction import as_received, compute_prediction
    top = float(np.max(grid))
    new_top = 1.1 * max(high, top)
    model = build_model(rig)
    while True:
        found = modes(model, speed=high / RPM_PER_RAD_S, count=min(count, model.ndof))
        if found[-1].frequency_hz >= need_hz or count >= model.ndof:
            break
        count *= 2
    count = max(n_modes, 1 + sum(m.frequency_hz < need_hz for m in found))
    step = top / max(grid.size - 1, 1)
    extended = compute_prediction(rig, (0.0, new_top), n_modes=count,
                                  n_speeds=int(math.ceil(new_top / step)) + 1)
    return as_received(extended)
