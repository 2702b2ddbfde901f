"""
The replay's verdicts: summary.json and the summary box an engineer reads first.

:func:`summary` turns a :class:`~rotor_monitor.offline.replay.ReplayResult`
into the JSON-ready document of summary.json (SI units or the unit in the
key name, rpm and Hz for speeds and frequencies); its ``headline``
(:func:`headline`) is the summary box: the API 684 verdict of every critical
that matters to the operating range, the worst vibration level with its time
and sensor, the model agreement, data-quality problems, instability onsets
and the alarms that tripped. Every critical not observed gets a reason from
the data (:func:`not_observed_reason`), every implausible pairing a flag
(:func:`plausibility_flags`).
"""
import math
from typing import TYPE_CHECKING

import numpy as np
from rotor_model.results import CriticalSpeed
from rotor_monitor.alarms import ISO_20816_ZONES_MM_S
from rotor_monitor.analysis.resonance import ResonanceConfig
from rotor_monitor.analysis.resonance_pairing import CriticalSpeedComparison, search_tolerance_pct
from rotor_monitor.offline.report_coverage import (
    coverage_summary,
    missing_text,
    run_clock,
    run_seconds,
    wall_clock,
)
from rotor_monitor.offline.report_json import finite
from rotor_monitor.records import ERROR, LEVEL_NAMES, WARN

if TYPE_CHECKING:
    from rotor_monitor.offline.result import ReplayResult

# Measured AF against predicted AF beyond this factor (either way) flags the pairing.
AF_RATIO_LIMIT = 3.0


def margin_band_rpm(rpm: float, margin_pct: float) -> tuple[float, float]:
    """Return the speeds (rpm) inside a critical's margin: N_c/(1+m) .. N_c/(1-m) (alarms.py)."""
    margin = margin_pct / 100.0 if math.isfinite(margin_pct) else 0.0
    return rpm / (1.0 + margin), rpm / max(1.0 - margin, 1e-3)


def iso_zone(velocity_rms_mm_s: float) -> str:
    """Return the ISO 20816-3 zone letter of an RMS velocity (mm/s), as the alarms use."""
    return 'ABCD'[int(np.searchsorted(ISO_20816_ZONES_MM_S, velocity_rms_mm_s, side='right'))]


def critical_label(critical: CriticalSpeed) -> str:
    """Return 'order x, mode i family whirl' of a predicted CriticalSpeed."""
    return f'{critical.order:g}x mode {critical.mode_index} {critical.family} {critical.whirl}'


def not_observed_reason(result: 'ReplayResult', comparison: CriticalSpeedComparison,
                        config: ResonanceConfig = ResonanceConfig()) -> str:
    """
    Return why a predicted critical has no measured resonance ('' when it has one).

    From the data: the speed range the run covered, the time it spent in the
    critical's pairing band (``config.search_pct`` capped by the critical's
    margin, as the pairing), the order-track points there against the
    ``config.band_points`` a half-power band needs, a resonance of the same
    order there that pairs with another mode, and the highest order-track
    level there against the track's median (``config.snr_db``).
    """
    if comparison.status == 'matched':
        return ''
    given = getattr(comparison, 'reason', '')
    if given:
        return given
    p = comparison.predicted
    low, high = result.measured_range_rpm
    if comparison.status == 'not reached':
        side = 'above' if p.rpm > high else 'below'
        return (f'speed never reached: the run covered {low:.0f}-{high:.0f} rpm, the critical is '
                f'{side} it')
    tol = float(search_tolerance_pct([p], config.search_pct)[0])
    band = (p.rpm * (1 - tol / 100.0), p.rpm * (1 + tol / 100.0))
    dwell = result.time_between(*band)
    where = f'{dwell:.1f} s within +/-{tol:.0f} % ({band[0]:.0f}-{band[1]:.0f} rpm)'
    for m in result.resonances:
        if math.isclose(m.order, p.order) and band[0] <= m.rpm <= band[1]:
            return (f'the {m.order:g}x resonance at {m.rpm:.0f} rpm in its band pairs with '
                    'another mode')
    store = result.store
    if store is None or not store.channels:
        return f'no order tracks to look in ({where})'
    points, best = 0, None
    for name in store.channels:
        rpm, amplitude, _ = store.track(p.order, name)
        inside = (rpm >= band[0]) & (rpm <= band[1])
        points = max(points, int(inside.sum()))
        floor = np.median(amplitude) if amplitude.size else 0.0
        if inside.any() and floor > 0:
            rise = 20 * math.log10(float(amplitude[inside].max()) / floor)
            if best is None or rise > best[0]:
                best = (rise, name)
    if points < config.band_points:
        return (f'passed too fast: {where}, {points} order-track point(s) where a '
                f'half-power band needs {config.band_points}')
    if best is None or best[0] < config.snr_db:
        level = f'{best[0]:+.1f} dB on {best[1]}' if best else 'no level'
        return (f'dwelt {where} but no resonance peak above noise: the highest {p.order:g}x level '
                f'there is {level} against the track median (a peak needs {config.snr_db:g} dB)')
    return (f'dwelt {where}; the {p.order:g}x level rises {best[0]:.1f} dB on {best[1]} but has '
            'no resonance shape (prominence, half-power band or phase turn)')


def plausibility_flags(comparison: CriticalSpeedComparison) -> list[str]:
    """Return the reasons a matched comparison is implausible (empty when it is not)."""
    if comparison.measured is None:
        return []
    flags = []
    predicted = comparison.predicted.amplification_factor
    measured = comparison.measured.amplification_factor
    if all(math.isfinite(v) and v > 0 for v in (predicted, measured)):
        ratio = measured / predicted
        if not 1.0 / AF_RATIO_LIMIT <= ratio <= AF_RATIO_LIMIT:
            flags.append(f'predicted AF {predicted:.1f} vs measured AF {measured:.1f} '
                         f'(x{ratio:.2g}, more than x{AF_RATIO_LIMIT:g} apart): check the '
                         'model damping or whether this peak is this mode')
    return flags


def _speed_at(result: 'ReplayResult', stamp_ns: int) -> float:
    """Return the reference speed (rpm) nearest in time to ``stamp_ns`` (NaN without speed)."""
    t_ns, rpm = result.speed.rows()
    if not t_ns.size:
        return math.nan
    return float(rpm[int(np.argmin(np.abs(t_ns - stamp_ns))), 0])


def worst_vibration(result: 'ReplayResult') -> dict | None:
    """Return the highest velocity RMS {sensor, velocity_rms_mm_s, t_s, rpm, zone}, or None."""
    if result.overall is None:
        return None
    t_ns, values = result.overall.rows()
    if not values.size or not np.isfinite(values).any():
        return None
    i, k = np.unravel_index(int(np.nanargmax(values)), values.shape)
    level = float(values[i, k])
    return {'sensor': result.channels[k], 'velocity_rms_mm_s': level,
            't_s': run_seconds(result, int(t_ns[i])), 'rpm': _speed_at(result, int(t_ns[i])),
            'zone': iso_zone(level)}


def model_agreement(result: 'ReplayResult') -> dict | None:
    """Return the matched criticals' model error {median, low, high (%), matched}, or None."""
    errors = [c.error_pct for c in result.comparisons
              if c.status == 'matched' and math.isfinite(c.error_pct)]
    if not errors:
        return None
    return {'median_error_pct': float(np.median(errors)), 'low_error_pct': min(errors),
            'high_error_pct': max(errors), 'matched': len(errors)}


def alarms_tripped(result: 'ReplayResult') -> list[dict]:
    """Return per alarm source that went above OK: worst level, count, first time, message."""
    tripped: dict[str, dict] = {}
    for e in result.events:
        if e.level not in (WARN, ERROR):
            continue
        entry = tripped.setdefault(e.source, {'source': e.source, 'level': e.level, 'count': 0,
                                              'first_t_s': run_seconds(result, e.stamp_ns),
                                              'message': e.message})
        entry['count'] += 1
        if e.level > entry['level']:
            entry['level'], entry['message'] = e.level, e.message
    return [dict(v, level=LEVEL_NAMES[v['level']])
            for v in sorted(tripped.values(), key=lambda v: (-v['level'], v['first_t_s']))]


def _critical_verdict(result: 'ReplayResult',
                      comparison: CriticalSpeedComparison) -> dict | None:
    """Return the summary-box row of a critical that matters to the operating range, or None."""
    p = comparison.predicted
    basis = 'measured' if comparison.status == 'matched' else 'predicted'
    if comparison.measured is not None and basis == 'measured':
        rpm, actual, required = (comparison.measured.rpm, comparison.actual_margin_pct,
                                 comparison.required_margin_pct)
    else:
        rpm, actual, required = p.rpm, p.actual_margin_pct, p.required_margin_pct
    if not (math.isfinite(actual) and math.isfinite(required)) or actual >= required:
        return None
    return {'critical': critical_label(p), 'order': p.order, 'predicted_rpm': p.rpm,
            'measured_rpm': comparison.measured.rpm if comparison.measured else None,
            'status': comparison.status, 'basis': basis, 'rpm': rpm,
            'actual_margin_pct': actual, 'required_margin_pct': required,
            'inside_range': actual < 0,
            'api684': f'violates API 684 ({basis})',
            'reason': not_observed_reason(result, comparison),
            'flags': plausibility_flags(comparison)}


def instability_onsets(result: 'ReplayResult') -> list[dict]:
    """
    Return the model's instability onsets in the run's prediction (rotor_model.campbell).

    One dict per mode whose damping ratio crosses zero: ``rpm`` (the onset on the
    reference shaft), ``mode``, ``frequency_hz``, ``mechanism``, ``min_damping_ratio``,
    ``reached`` whether the run went above the onset.
    """
    top = result.measured_range_rpm[1] if result.measured_range_rpm else 0.0
    return [{'rpm': float(o.rpm), 'mode': f'{o.mode_index} {o.family} {o.whirl}',
             'frequency_hz': float(o.frequency_hz), 'mechanism': o.mechanism,
             'min_damping_ratio': float(o.min_damping_ratio), 'from_start': bool(o.from_start),
             'reached': bool(top >= o.rpm)}
            for o in result.prediction.campbell.instability_onsets]


def headline(result: 'ReplayResult') -> dict:
    """
    Return the summary box: what an engineer must read first.

    ``criticals`` every critical (measured where it was, else predicted)
    short of its API 684 separation margin from the operating range, with its
    status and, for one not observed, the reason; ``criticals_clear`` how
    many others keep their margin; ``worst_vibration``; ``model_agreement``;
    ``data_quality`` the sentences of :func:`missing_text`; ``alarms_tripped``;
    ``instability_onsets``; ``run`` the start time (ISO) and run length.
    """
    rows = [_critical_verdict(result, c) for c in result.comparisons]
    prov = result.provenance
    start = prov.get('start_ns') if prov.get('start_ns') is not None else result.coverage.first_ns
    return {
        'criticals': [r for r in rows if r is not None],
        'criticals_clear': sum(r is None for r in rows),
        'worst_vibration': worst_vibration(result),
        'model_agreement': model_agreement(result),
        'data_quality': missing_text(result),
        'alarms_tripped': alarms_tripped(result),
        'instability_onsets': instability_onsets(result),
        'run': {'start': wall_clock(start) if start is not None else None,
                'duration': run_clock(result.duration_s)},
    }


def summary(result: 'ReplayResult') -> dict:
    """
    Return the JSON document of a ReplayResult (summary.json).

    Each critical-speed comparison carries ``reason`` (why it was not
    observed, '' when matched) and ``flags`` (why a pairing is implausible);
    ``headline`` is the summary box (:func:`headline`).
    """
    pred = result.prediction
    counts: dict[str, int] = {}
    for e in result.events:
        key = f'{e.source}:{LEVEL_NAMES[e.level]}:{e.kind}'
        counts[key] = counts.get(key, 0) + 1
    wall = max(result.wall_s, 1e-9)
    return {
        'rig': pred.rig,
        'provenance': result.provenance,
        'replay': {'wall_s': result.wall_s, 'data_s': result.duration_s,
                   'real_time_factor': result.duration_s / wall,
                   'measured_speed_range_rpm': [finite(v) for v in result.measured_range_rpm],
                   'channels': list(result.channels)},
        'operating_range_rpm': list(pred.campbell.operating_range_rpm),
        'predicted_critical_speeds': [c.as_dict() for c in pred.critical_speeds],
        'measured_resonances': [m.as_dict() for m in result.resonances],
        'critical_speed_comparison': [
            dict(c.as_dict(), reason=not_observed_reason(result, c),
                 flags=plausibility_flags(c)) for c in result.comparisons],
        'unexplained_resonances': [m.as_dict() for m in result.unpaired],
        'alarms': {
            'events': [{'t_s': run_seconds(result, e.stamp_ns), 'stamp_ns': e.stamp_ns,
                        'source': e.source, 'level': LEVEL_NAMES[e.level], 'kind': e.kind,
                        'message': e.message} for e in result.events],
            'counts': counts,
            'final': [{'source': s.source, 'level': LEVEL_NAMES[s.level],
                       'message': s.message, 'values': dict(s.values)}
                      for s in result.statuses],
        },
        'coverage': coverage_summary(result),
        'missing': missing_text(result),
        'counters': result.counters,
        'headline': headline(result),
    }
