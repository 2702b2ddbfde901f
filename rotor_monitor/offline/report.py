"""
Replay report: a self-contained report.html, summary.json with the same numbers.

:func:`summary` turns a :class:`~rotor_monitor.offline.replay.ReplayResult` into a
JSON-ready dict (SI units or the unit in the key name, rpm and Hz for
speeds and frequencies; ``headline`` holds the summary box); :func:`write_report`
writes ``summary.json`` and ``report.html`` into a directory. The HTML opens
with the summary box (:func:`headline`: the API 684 verdict of every
critical that matters to the operating range, the worst vibration level
with its time and sensor, the model agreement, data-quality problems and the
alarms that tripped), then embeds every plot as a base64 PNG (matplotlib,
Agg), so the one file can be mailed or archived:

* speed against run time with the operating range and only the critical
  speeds the run approached (API 684 margin shaded for those that matter to
  the range), and the alarm timeline (one row per alarm source, by level);
* measured against predicted Campbell diagram: predicted modes and order
  lines, the measured spectral peaks, predicted and measured critical speeds;
* cascade (waterfall) of the spectra against speed per sensor, with the
  same overlays, cut to the speeds the run covered;
* Bode (displacement amplitude and phase against speed, one speed axis for
  every order) and polar plots of the order tracks (points of a sensor
  quieter than ``POLAR_FLOOR`` of the loudest are left out);
* the order map (order spectrum against speed) of every sensor;
* tables: predicted vs measured critical speeds (error %, AF, API 684
  margins, time inside the margin, why a critical was not observed, flags
  for implausible pairings), resonances no prediction explains, alarm
  events, final alarm states (ISO 20816 zones explained), data coverage and
  what was missing, counters by kind, model and bag provenance.

Every image plot has a colour bar with its unit; an empty speed bin the run
passed through takes the nearest spectrum (a spectrum spans several bins at a
fast ramp), a speed the run never had is masked grey.
"""
import base64
from datetime import datetime, timezone
import html
import io
import json
import math
import os
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402 - the backend must be chosen first
from matplotlib.ticker import FuncFormatter, MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402
from rotor_model.results import CriticalSpeed  # noqa: E402
from rotor_monitor.alarms import ISO_20816_ZONES_MM_S  # noqa: E402
from rotor_monitor.analysis.order_store import displacement_amplitude  # noqa: E402
from rotor_monitor.analysis.order_tracking import DIRECTIONS  # noqa: E402
from rotor_monitor.analysis.resonance import ResonanceConfig  # noqa: E402
from rotor_monitor.analysis.resonance_pairing import (  # noqa: E402
    CriticalSpeedComparison,
    search_tolerance_pct,
)
from rotor_monitor.records import ERROR, LEVEL_NAMES, WARN  # noqa: E402

if TYPE_CHECKING:
    from rotor_monitor.offline.replay import ReplayResult

NS = 1_000_000_000
LEVEL_COLOURS = ('#4caf50', '#ffb300', '#e53935', '#9e9e9e')
PASS_STYLE = {'run-up': '-', 'coast-down': '--', 'steady': ':'}
# Polar plot: points below this fraction of the loudest sensor's peak displacement are not
# drawn (their phase is noise, a quiet sensor's curve is a tangle).
POLAR_FLOOR = 0.1
# Measured AF against predicted AF beyond this factor (either way) flags the pairing.
AF_RATIO_LIMIT = 3.0
# Colour of the image plots' masked (no data) bins.
NO_DATA_COLOUR = '#d0d0d0'
ZONE_TEXT = {'A': 'newly commissioned', 'B': 'unrestricted long-term operation',
             'C': 'restricted operation', 'D': 'vibration may cause damage'}


def _finite(value):
    """Return ``value`` as float, or None for NaN/inf/None (JSON has no NaN)."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def jsonable(value):
    """Return ``value`` with numpy scalars/arrays as Python and NaN/inf as None (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _finite(value)
    return value


def _seconds(result, stamp_ns):
    """Return a time (ns) as seconds from the first item of the replay."""
    first = result.coverage.first_ns or 0
    return (stamp_ns - first) / NS


def _intervals(result, intervals):
    """Return merged Intervals as [{start_s, end_s}] from the start of the data."""
    return [{'start_s': _seconds(result, a), 'end_s': _seconds(result, b)}
            for a, b in intervals.spans]


def coverage_summary(result):
    """Return the data coverage (what was there, what was missing) as a dict."""
    c = result.coverage
    prov = result.provenance
    out = {
        'data_start_s': 0.0, 'data_end_s': result.duration_s,
        'vibration_blocks': c.blocks, 'speed_samples': c.speed_samples,
        'vibration_span_s': [_seconds(result, c.vibration_first_ns),
                             _seconds(result, c.vibration_last_ns)]
        if c.vibration_first_ns is not None else None,
        'speed_span_s': [_seconds(result, c.speed_first_ns), _seconds(result, c.speed_last_ns)]
        if c.speed_first_ns is not None else None,
        'stream_gaps': _intervals(result, c.stream_gaps),
        'stream_gap_total_s': c.stream_gaps.total_ns / NS,
        'speed_gaps': _intervals(result, c.speed_gaps),
        'speed_gap_total_s': c.speed_gaps.total_ns / NS,
        'channel_time_s': {k: v / NS for k, v in c.channel_time_ns.items()},
        'sensor_problems': {
            name: {kind: {'total_s': iv.total_ns / NS, 'intervals': _intervals(result, iv)}
                   for kind, iv in kinds.items()}
            for name, kinds in c.sensor_problems.items()},
        'damaged': c.damaged,
        'metadata_end_s': None,
        'missing_end_s': None,
    }
    if prov.get('end_ns') is not None and c.first_ns is not None:
        out['metadata_end_s'] = _seconds(result, prov['end_ns'])
        out['missing_end_s'] = max(0.0, (prov['end_ns'] - c.last_ns) / NS)
    return out


def missing_text(result):
    """Return a list of sentences saying what the bag did not hold (empty if complete)."""
    cov = coverage_summary(result)
    lines = []
    if cov['damaged']:
        lines.append(f'The bag ends in damage after {cov["data_end_s"]:.1f} s of data: '
                     f'{cov["damaged"]}')
    if cov['missing_end_s'] and cov['missing_end_s'] > 0.5:
        lines.append(f'The bag metadata says the recording lasted to {cov["metadata_end_s"]:.1f} '
                     f's; {cov["missing_end_s"]:.1f} s at the end were not readable.')
    for what, key in (('vibration stream', 'stream_gaps'), ('speed', 'speed_gaps')):
        gaps = cov[key]
        if gaps:
            spans = ', '.join(f'{g["start_s"]:.1f}-{g["end_s"]:.1f} s' for g in gaps[:8])
            more = f' and {len(gaps) - 8} more' if len(gaps) > 8 else ''
            lines.append(f'{len(gaps)} gap(s) in the {what}, {cov[key[:-1] + "_total_s"]:.1f} s '
                         f'in all: {spans}{more}.')
    for name, kinds in cov['sensor_problems'].items():
        for kind, info in kinds.items():
            spans = ', '.join(f'{g["start_s"]:.1f}-{g["end_s"]:.1f} s'
                              for g in info['intervals'][:6])
            label = kind.replace('_blocks', '').replace('nonfinite', 'NaN/inf')
            lines.append(f'Sensor {name}: {label} data for {info["total_s"]:.1f} s ({spans}); '
                         'excluded from the order tracks and vibration alarms there.')
    skipped = [f'{n} {kind}' for kind, n in result.counters.get('source_faults', {}).items()]
    skipped += [f'{n} {topic} {kind}' for topic, kinds in
                result.counters.get('rejected', {}).items() for kind, n in kinds.items()]
    if skipped:
        lines.append(f'Input not used: {", ".join(skipped)} (counters in summary.json).')
    if not result.resonances and result.store is not None:
        lines.append('No resonance peak was found in the order tracks.')
    return lines


def summary(result: 'ReplayResult') -> dict:
    """
    Return the JSON document of a ReplayResult (summary.json).

    Each critical-speed comparison carries ``reason`` (why it was not
    observed, '' when matched) and ``flags`` (why a pairing is implausible);
    ``headline`` is the summary box (:func:`headline`).
    """
    pred = result.prediction
    counts = {}
    for e in result.events:
        key = f'{e.source}:{LEVEL_NAMES[e.level]}:{e.kind}'
        counts[key] = counts.get(key, 0) + 1
    wall = max(result.wall_s, 1e-9)
    return {
        'rig': pred.rig,
        'provenance': result.provenance,
        'replay': {'wall_s': result.wall_s, 'data_s': result.duration_s,
                   'real_time_factor': result.duration_s / wall,
                   'measured_speed_range_rpm': [_finite(v) for v in result.measured_range_rpm],
                   'channels': list(result.channels)},
        'operating_range_rpm': list(pred.campbell.operating_range_rpm),
        'predicted_critical_speeds': [c.as_dict() for c in pred.critical_speeds],
        'measured_resonances': [m.as_dict() for m in result.resonances],
        'critical_speed_comparison': [
            dict(c.as_dict(), reason=not_observed_reason(result, c),
                 flags=plausibility_flags(c)) for c in result.comparisons],
        'unexplained_resonances': [m.as_dict() for m in result.unpaired],
        'alarms': {
            'events': [{'t_s': _seconds(result, e.stamp_ns), 'stamp_ns': e.stamp_ns,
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


def run_clock(seconds: float) -> str:
    """Return a run time (s from the start of the data) as 'm:ss.s' ('-' for None/NaN)."""
    seconds = _finite(seconds)
    if seconds is None:
        return '-'
    sign = '-' if seconds < 0 else ''
    minutes, rest = divmod(abs(seconds), 60.0)
    return f'{sign}{int(minutes)}:{rest:04.1f}'


def wall_clock(stamp_ns: int) -> str:
    """Return an epoch time (ns) as ISO 8601 UTC with the local time beside it."""
    utc = datetime.fromtimestamp(stamp_ns / NS, tz=timezone.utc)
    local = utc.astimezone()
    return (f'{utc.isoformat(timespec="seconds").replace("+00:00", "Z")} '
            f'({local.isoformat(timespec="seconds")} local)')


def margin_band_rpm(rpm: float, margin_pct: float) -> tuple:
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
        rise = f'{best[0]:+.1f} dB on {best[1]}' if best else 'no level'
        return (f'dwelt {where} but no resonance peak above noise: the highest {p.order:g}x level '
                f'there is {rise} against the track median (a peak needs {config.snr_db:g} dB)')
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


def _speed_at(result, stamp_ns: int) -> float:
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
            't_s': _seconds(result, int(t_ns[i])), 'rpm': _speed_at(result, int(t_ns[i])),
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
    tripped = {}
    for e in result.events:
        if e.level not in (WARN, ERROR):
            continue
        entry = tripped.setdefault(e.source, {'source': e.source, 'level': e.level, 'count': 0,
                                              'first_t_s': _seconds(result, e.stamp_ns),
                                              'message': e.message})
        entry['count'] += 1
        if e.level > entry['level']:
            entry['level'], entry['message'] = e.level, e.message
    return [dict(v, level=LEVEL_NAMES[v['level']])
            for v in sorted(tripped.values(), key=lambda v: (-v['level'], v['first_t_s']))]


def _critical_verdict(result, comparison):
    """Return the summary-box row of a critical that matters to the operating range, or None."""
    p = comparison.predicted
    basis = 'measured' if comparison.status == 'matched' else 'predicted'
    if basis == 'measured':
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
    ``run`` the start time (ISO) and run length.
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


def _png(fig):
    """Return a figure as a base64 PNG string and close it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format='png', dpi=90, bbox_inches='tight')
    plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode('ascii')


def _run_time_axis(ax):
    """Label an x axis in run time m:ss."""
    ax.xaxis.set_major_formatter(FuncFormatter(lambda s, _: run_clock(s)[:-2]))
    ax.set_xlabel('run time (m:ss from the start of the data)')


def _data_rpm(result):
    """Return the speed axis (rpm) of the run: the measured range padded 3 %."""
    low, high = result.measured_range_rpm
    if not (math.isfinite(low) and math.isfinite(high) and high > 0):
        return 0.0, float(result.cascade.edges_rpm[-1])
    return 0.97 * low, 1.03 * high


def speed_covered(result: 'ReplayResult', centres_rpm: np.ndarray) -> np.ndarray:
    """
    Return a mask (n,) of the speeds ``centres_rpm`` (n,) the reference speed passed through.

    Two consecutive speed samples cover every speed between them unless a
    speed gap (``coverage.speed_gaps``) lies between them.
    """
    t_ns, rpm = result.speed.rows()
    centres_rpm = np.asarray(centres_rpm, dtype=float)
    covered = np.zeros(centres_rpm.size, bool)
    if not t_ns.size:
        return covered
    speed = rpm[:, 0]
    gaps = result.coverage.speed_gaps.spans
    for k in range(speed.size):
        a, b = (speed[k], speed[k + 1]) if k + 1 < speed.size else (speed[k], speed[k])
        if k + 1 < speed.size and any(g0 <= t_ns[k + 1] and t_ns[k] <= g1 for g0, g1 in gaps):
            b = a
        low, high = min(a, b), max(a, b)
        i, j = np.searchsorted(centres_rpm, [low, high])
        covered[max(i - 1, 0):j + 1] = True
    return covered


def _fill_gaps(values, occupied, covered):
    """
    Return ``values`` (n_bins, ...) with the empty speed bins filled or masked.

    At a fast ramp a spectrum spans several speed bins, so an empty bin the
    speed passed through (``covered`` (n_bins,)) takes the value of the nearest
    ``occupied`` bin; the speeds the run did not cover are masked.
    """
    index = np.flatnonzero(occupied)
    out = np.ma.masked_all(values.shape)
    if not index.size:
        return out
    bins = np.arange(values.shape[0])
    after = index[np.clip(np.searchsorted(index, bins), 0, index.size - 1)]
    before = index[np.clip(np.searchsorted(index, bins) - 1, 0, index.size - 1)]
    nearest = np.where(np.abs(before - bins) <= np.abs(after - bins), before, after)
    fill = occupied | covered
    out[fill] = values[nearest[fill]]
    return out


def _image_cmap(name):
    """Return a colour map with masked bins drawn NO_DATA_COLOUR."""
    return matplotlib.colormaps[name].with_extremes(bad=NO_DATA_COLOUR)


def _campbell_overlay(ax, result, rpm_range):
    """Draw the predicted modes, order lines and critical speeds on an (rpm, Hz) axis."""
    camp = result.prediction.campbell
    low, high = rpm_range
    flexible = [mode for mode in camp.modes if mode.family != 'rigid']
    for k, mode in enumerate(flexible):
        ax.plot(camp.speeds_rpm, mode.frequency_hz, color='white', lw=0.8, alpha=0.8,
                label='predicted modes' if k == 0 else None)
    rpm = np.array([0.0, high])
    for k, order in enumerate(sorted({*camp.orders, *result.store.orders})):
        ax.plot(rpm, order * rpm / 60.0, color='cyan', lw=0.6, ls='--', alpha=0.7,
                label='order lines' if k == 0 else None)
        ax.annotate(f'{order:g}x', (high, order * high / 60.0), color='cyan',
                    fontsize=7, xytext=(2, 0), textcoords='offset points', annotation_clip=True)
    crit = [c for c in result.prediction.critical_speeds if low <= c.rpm <= high]
    ax.scatter([c.rpm for c in crit], [c.frequency_hz for c in crit], s=30,
               facecolors='none', edgecolors='white', label='predicted critical')
    ax.scatter([m.rpm for m in result.resonances], [m.frequency_hz for m in result.resonances],
               marker='*', s=80, color='red', label='measured critical')


def campbell_figure(result: 'ReplayResult') -> str:
    """Return the measured-vs-predicted Campbell diagram (PNG base64)."""
    cas = result.cascade
    rpm_range = _data_rpm(result)
    fig, ax = plt.subplots(figsize=(10, 6))
    ax.set_facecolor('#263238')
    if cas.peaks is not None and (cas.peaks >= 2).any():  # cells seen in 2+ spectra
        i, j = np.nonzero(cas.peaks >= 2)
        rpm_c = 0.5 * (cas.edges_rpm[i] + cas.edges_rpm[i + 1])
        hz_c = 0.5 * (cas.peak_edges_hz[j] + cas.peak_edges_hz[j + 1])
        counts = cas.peaks[i, j]
        # yellow-green, apart from the red measured criticals and the cyan order lines
        dots = ax.scatter(rpm_c, hz_c, s=6, c=counts, cmap='summer_r', vmin=2,
                          vmax=max(3, int(counts.max())), label='measured spectral peaks')
        fig.colorbar(dots, ax=ax, pad=0.01, ticks=MaxNLocator(integer=True),
                     label='spectra with a peak in the cell (count)')
    _campbell_overlay(ax, result, rpm_range)
    ax.set_xlim(*rpm_range)
    ax.set_ylim(0, float(cas.peak_edges_hz[-1]))
    ax.set_xlabel('reference speed (rpm)')
    ax.set_ylabel('frequency (Hz)')
    ax.set_title('Campbell diagram: predicted against measured')
    ax.legend(loc='upper left', bbox_to_anchor=(0.0, -0.12), ncol=5, fontsize=8,
              facecolor='#263238', labelcolor='white')
    return _png(fig)


def cascade_figure(result: 'ReplayResult') -> str | None:
    """Return the cascade of spectra against speed per sensor, Campbell overlaid (PNG)."""
    cas = result.cascade
    if cas.count is None or not cas.count.any():
        return None
    n = len(cas.channels)
    cols = 2 if n > 1 else 1
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(7.5 * cols, 4.8 * rows), squeeze=False,
                             constrained_layout=True)
    keep = cas.count > 0
    mean = np.zeros(cas.amplitude_sum.shape)
    mean[keep] = cas.amplitude_sum[keep] / cas.count[keep][:, None, None]
    centres = 0.5 * (cas.edges_rpm[1:] + cas.edges_rpm[:-1])
    db = _fill_gaps(20 * np.log10(np.maximum(mean, 1e-6)), keep, speed_covered(result, centres))
    rpm_range = _data_rpm(result)
    cmap = _image_cmap('viridis')
    for k, name in enumerate(cas.channels):
        ax = axes[k // cols][k % cols]
        image = db[:, :, k]
        finite = image.compressed()
        low = np.percentile(finite, 5) if finite.size else -60
        mesh = ax.pcolormesh(centres, cas.freqs_hz, image.T, shading='nearest', cmap=cmap,
                             vmin=low, vmax=finite.max() if finite.size else 0)
        fig.colorbar(mesh, ax=ax, pad=0.01, label='amplitude (dB re 1 m/s^2 peak)')
        _campbell_overlay(ax, result, rpm_range)
        ax.set_xlim(*rpm_range)
        ax.set_ylim(0, float(cas.freqs_hz[-1]))
        ax.set_title(f'{name}')
        ax.set_xlabel('reference speed (rpm)')
        ax.set_ylabel('frequency (Hz)')
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis('off')
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='outside lower center', ncol=4, fontsize=8,
               facecolor='#263238', labelcolor='white')
    fig.suptitle('Cascade of spectra against speed; grey: speeds with no spectrum')
    return _png(fig)


def approached_criticals(result: 'ReplayResult') -> list[CriticalSpeed]:
    """Return the predicted criticals whose API 684 margin band the run's speed entered."""
    return [c for c in result.prediction.critical_speeds
            if result.time_between(*margin_band_rpm(c.rpm, c.required_margin_pct)) > 0]


def _spread_labels(values, spacing):
    """Return label positions: ``values`` in order, pushed apart by at least ``spacing``."""
    out = []
    for v in values:
        out.append(max(v, out[-1] + spacing) if out else v)
    return out


def speed_alarm_figure(result: 'ReplayResult') -> str:
    """Return speed against run time with the criticals it approached, and the alarm timeline."""
    t_ns, rpm = result.speed.rows()
    sources = sorted({e.source for e in result.events})
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(12, 5 + 0.25 * len(sources)), sharex=True,
                                  gridspec_kw={'height_ratios': [3, 1 + 0.15 * len(sources)]})
    t = _seconds(result, t_ns) if t_ns.size else np.zeros(0)
    ax.plot(t, rpm[:, 0] if rpm.size else [], color='k', lw=1.2, label='reference speed')
    low, high = _data_rpm(result)
    low = 0.0 if low < 0.5 * high else low
    op_min, op_max = result.prediction.campbell.operating_range_rpm
    ax.axhspan(op_min, op_max, facecolor='none', edgecolor='#2e7d32', hatch='//', lw=0,
               alpha=0.25, label=f'operating range {op_min:.0f}-{op_max:.0f} rpm')
    crits = sorted(approached_criticals(result), key=lambda c: c.rpm)
    orders = sorted({c.order for c in crits})
    colour = {o: f'C{k + 1}' for k, o in enumerate(orders)}
    # Shaded: the measured criticals short of their margin (the ones the summary names).
    concern = {id(c.predicted): c for c in result.comparisons
               if c.status == 'matched' and c.margin_ok is False}
    high = max([high] + [c.rpm * 1.02 for c in crits])
    for c in crits:
        ax.axhline(c.rpm, color=colour[c.order], lw=0.8)
        if id(c) in concern:
            seen = concern[id(c)]
            ax.axhspan(*margin_band_rpm(seen.measured.rpm, seen.required_margin_pct),
                       color=colour[c.order], alpha=0.08, lw=0)
    spacing = 0.035 * (high - low)
    for c, y in zip(crits, _spread_labels([c.rpm for c in crits], spacing)):
        ax.annotate(f'{c.rpm:.0f} {c.order:g}x m{c.mode_index}', xy=(1.0, c.rpm),
                    xycoords=('axes fraction', 'data'), xytext=(1.005, y),
                    textcoords=('axes fraction', 'data'), fontsize=7, color=colour[c.order],
                    va='center', annotation_clip=False)
    for m in result.resonances:
        ax.axhline(m.rpm, color='red', lw=0.8, ls='--')
    for o in orders:
        ax.plot([], [], color=colour[o], label=f'predicted {o:g}x critical')
    ax.fill_between([], [], color='0.5', alpha=0.2,
                    label='API 684 margin of a measured critical short of it')
    ax.plot([], [], color='red', ls='--', label='measured critical')
    ax.set_ylim(low, high)
    ax.set_xlim(0.0, max(result.duration_s, 1e-3))
    ax.set_ylabel('speed (rpm)')
    ax.set_title(f'Reference speed and the {len(crits)} predicted critical speeds the run '
                 'approached (of ' f'{len(result.prediction.critical_speeds)})')
    ax.legend(loc='upper left', bbox_to_anchor=(1.09, 1.0), fontsize=8)
    end = result.duration_s
    for row, source in enumerate(sources):
        level_events = [e for e in result.events if e.source == source and e.kind == 'level']
        for k, e in enumerate(level_events):
            # initial states carry the stamp they were created with (before the data)
            start = max(0.0, _seconds(result, e.stamp_ns))
            stop = max(0.0, _seconds(result, level_events[k + 1].stamp_ns)) \
                if k + 1 < len(level_events) else end
            ax2.broken_barh([(start, max(stop - start, end * 1e-3))], (row - 0.4, 0.8),
                            color=LEVEL_COLOURS[e.level])
        marks = [_seconds(result, e.stamp_ns) for e in result.events
                 if e.source == source and e.kind != 'level']
        ax2.plot(marks, [row] * len(marks), 'kv', ms=4)
    ax2.set_yticks(range(len(sources)))
    ax2.set_yticklabels(sources, fontsize=7)
    _run_time_axis(ax2)
    ax2.set_title('Alarm timeline (green OK, amber WARN, red ERROR, grey STALE; '
                  'triangles: events)', fontsize=9)
    return _png(fig)


def bode_figure(result: 'ReplayResult', order: float) -> str | None:
    """Return the Bode plot (displacement, phase) of one order for every sensor (PNG)."""
    store = result.store
    if store is None or not store.channels:
        return None
    fig, (amp_ax, phase_ax) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    phase_known = store.phase_references == {'tach'}
    for k, name in enumerate(store.channels):
        colour = f'C{k}'
        for direction in DIRECTIONS[:2]:
            rpm, amplitude, vector = store.track(order, name, (direction,))
            if not rpm.size:
                continue
            disp = displacement_amplitude(rpm, order, amplitude) * 1e6
            amp_ax.semilogy(rpm, disp, color=colour, ls=PASS_STYLE[direction], lw=0.9,
                            label=f'{name} {direction}')
            if phase_known:
                phase_ax.plot(rpm, np.degrees(np.angle(vector)), '.', color=colour, ms=1.5)
    rpm_range = _data_rpm(result)
    for c in result.prediction.critical_speeds:
        if math.isclose(c.order, order) and rpm_range[0] <= c.rpm <= rpm_range[1]:
            amp_ax.axvline(c.rpm, color='orange', lw=0.7)
    for m in result.resonances:
        if math.isclose(m.order, order):
            amp_ax.axvline(m.rpm, color='red', ls='--', lw=0.8)
            for hp in m.passes.values():
                if math.isfinite(hp.low_rpm) and math.isfinite(hp.high_rpm):
                    amp_ax.axvspan(hp.low_rpm, hp.high_rpm, color='red', alpha=0.08)
    amp_ax.plot([], [], color='orange', lw=0.7, label='predicted critical')
    amp_ax.plot([], [], color='red', ls='--', lw=0.8, label='measured (half-power band)')
    amp_ax.set_xlim(*rpm_range)
    amp_ax.set_ylabel('displacement (um peak)')
    amp_ax.set_title(f'Bode plot of order {order:g}x')
    amp_ax.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    phase_ax.set_ylabel('phase (deg)' + ('' if phase_known else ' - no tach angle'))
    phase_ax.set_xlabel('reference speed (rpm)')
    phase_ax.set_ylim(-180, 180)
    return _png(fig)


def steady_phase(vector: np.ndarray, max_step_deg: float) -> np.ndarray:
    """
    Return a mask (k,) of the order-track points whose phase is signal, not noise.

    ``vector`` (k,) complex order-track points sorted by speed. A point is kept
    when its phase differs by at most ``max_step_deg`` from both neighbours (a
    response turns its phase smoothly; noise jumps at random).
    """
    step = np.degrees(np.abs(np.angle(vector[1:] / np.where(vector[:-1] == 0, 1, vector[:-1]))))
    smooth = step <= max_step_deg
    keep = np.zeros(vector.size, bool)
    if vector.size >= 3:
        keep[1:-1] = smooth[:-1] & smooth[1:]
    return keep


def polar_figure(result: 'ReplayResult', order: float = 1.0,
                 config: ResonanceConfig = ResonanceConfig()) -> str | None:
    """
    Return the polar plot of one order's run-up vectors for every sensor (PNG), or None.

    Left out (their phase is noise, a quiet sensor's curve is a tangle): points
    whose phase jumps more than ``config.max_phase_step_deg`` from a neighbour
    (:func:`steady_phase`) and points below POLAR_FLOOR of the largest kept
    displacement; a sensor with none left is named in the title instead.
    """
    store = result.store
    if store is None or store.phase_references != {'tach'}:
        return None
    curves = {}
    for name in store.channels:
        rpm, _, vector = store.track(order, name, ('run-up',))
        keep = steady_phase(vector, config.max_phase_step_deg)
        if keep.any():
            disp = displacement_amplitude(rpm, order, np.abs(vector)) * 1e6
            curves[name] = (np.where(keep, np.angle(vector), np.nan), np.where(keep, disp, np.nan))
    if not curves:
        return None
    floor = POLAR_FLOOR * max(float(np.nanmax(d)) for _, d in curves.values())
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection='polar')
    quiet = [name for name in store.channels if name not in curves]
    for k, name in enumerate(store.channels):
        if name not in curves:
            continue
        angle, disp = curves[name]
        loud = disp >= floor
        if not loud.any():
            quiet.append(name)
            continue
        ax.plot(np.where(loud, angle, np.nan), np.where(loud, disp, np.nan), color=f'C{k}',
                lw=0.9, marker='.', ms=2, label=name)
    note = '\nnot drawn (no steady phase above the floor): ' + ', '.join(quiet) if quiet else ''
    ax.set_title(f'Polar plot of order {order:g}x, run-up (um peak). Left out: points under '
                 f'{floor:.2g} um ({POLAR_FLOOR:.0%} of the peak) or whose phase jumps more than '
                 f'{config.max_phase_step_deg:g} deg (noise){note}', fontsize=9, wrap=True)
    ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.08, 1.0))
    return _png(fig)


def order_map_figure(result: 'ReplayResult') -> str | None:
    """Return the order map (order spectrum against speed) of every sensor (PNG)."""
    om = result.order_map
    if om is None or om.amplitude_sum is None or (om.count > 0).sum() < 2:
        return None
    keep = om.count > 0
    first, last = np.flatnonzero(keep)[[0, -1]]
    mean = np.zeros(om.amplitude_sum.shape)
    mean[keep] = om.amplitude_sum[keep] / om.count[keep][:, None, None]
    db = _fill_gaps(20 * np.log10(np.maximum(mean, 1e-6)), keep,
                    speed_covered(result, om.bins.centres_rpm))[first:last + 1]
    rpm = om.bins.centres_rpm[first:last + 1]
    n = len(om.channels)
    cols = 2 if n > 1 else 1
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(7.5 * cols, 4.2 * rows), squeeze=False,
                             constrained_layout=True)
    cmap = _image_cmap('magma')
    for k, name in enumerate(om.channels):
        ax = axes[k // cols][k % cols]
        image = db[:, :, k]
        finite = image.compressed()
        mesh = ax.pcolormesh(rpm, om.orders, image.T, shading='nearest', cmap=cmap,
                             vmin=np.percentile(finite, 5), vmax=finite.max())
        fig.colorbar(mesh, ax=ax, pad=0.01, label='amplitude (dB re 1 m/s^2 peak)')
        ax.set_title(name)
        ax.set_xlabel('reference speed (rpm)')
        ax.set_ylabel('order')
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis('off')
    fig.suptitle('Order map: order spectrum against speed; grey: speeds with no data')
    return _png(fig)


def _table(headers, rows, classes=None):
    """Return an HTML table (cells escaped); ``classes`` optional CSS class per row."""
    head = ''.join(f'<th>{html.escape(str(h))}</th>' for h in headers)
    classes = classes or [''] * len(rows)
    body = ''.join((f'<tr class="{cls}">' if cls else '<tr>')
                   + ''.join(f'<td>{html.escape(str(c))}</td>' for c in row) + '</tr>'
                   for row, cls in zip(rows, classes))
    return f'<table><tr>{head}</tr>{body}</table>'


def _fmt(value, digits=1):
    """Return a number for a table cell ('-' for None/NaN)."""
    value = _finite(value)
    return '-' if value is None else f'{value:.{digits}f}'


def _comparison_rows(doc):
    """Rows of the predicted-vs-measured critical speed table."""
    rows = []
    for c in doc['critical_speed_comparison']:
        ok = {True: 'yes', False: 'NO', None: '-'}[c['margin_ok']]
        note = '; '.join(c['flags']) or c['reason']
        rows.append([f'{c["order"]:g}x', f'{c["mode_index"]} {c["family"]} {c["whirl"]}',
                     _fmt(c['predicted_rpm'], 0), _fmt(c['predicted_frequency_hz'], 2),
                     _fmt(c['measured_rpm'], 0), _fmt(c['measured_frequency_hz'], 2),
                     _fmt(c['error_pct'], 2), _fmt(c['predicted_af']), _fmt(c['measured_af']),
                     _fmt(c['required_margin_pct']), _fmt(c['actual_margin_pct']), ok,
                     _fmt(c['time_within_margin_s']), c['status'], note])
    return rows


def flatten_counters(counters: dict, prefix: str = '') -> list[tuple]:
    """Return nested counters as (kind, name, value) rows, the kind being the top-level key."""
    rows = []
    for key, value in counters.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            rows += flatten_counters(value, name)
        else:
            kind, _, rest = name.partition('.')
            rows.append((kind, rest or kind, value))
    return rows


def _counters_html(counters):
    """Return the counters as a table grouped by kind, zero and empty entries folded."""
    rows = flatten_counters(counters)
    shown = [r for r in rows if r[2] not in (0, '', None, [], False)]
    zero = [f'{k}.{n}' if n != k else k for k, n, v in rows if v in (0, '', None, [], False)]
    out = _table(['kind', 'counter', 'value'], [[k, n, v] for k, n, v in shown])
    if zero:
        out += (f'<details><summary>{len(zero)} counters are zero</summary><p class="small">'
                + html.escape(', '.join(zero)) + '</p></details>')
    return out


def _summary_box(doc):
    """Return the HTML of the summary box (doc['headline'])."""
    head = doc['headline']
    op = doc['operating_range_rpm']
    crits = head['criticals']
    measured = [c for c in crits if c['basis'] == 'measured']
    lines = []
    if crits:
        inside = sum(c['inside_range'] for c in crits)
        lines.append(f'<b class="bad">{len(crits)} critical speed(s) short of the API 684 '
                     f'margin from the operating range {op[0]:.0f}-{op[1]:.0f} rpm</b> '
                     f'({inside} inside it; {len(measured)} measured, '
                     f'{len(crits) - len(measured)} only predicted); '
                     f'{head["criticals_clear"]} other(s) keep their margin.')
    else:
        lines.append(f'<b class="good">Every critical speed keeps its API 684 margin from the '
                     f'operating range {op[0]:.0f}-{op[1]:.0f} rpm.</b>')
    worst = head['worst_vibration']
    if worst:
        lines.append(f'Worst vibration <b>{worst["velocity_rms_mm_s"]:.1f} mm/s RMS</b> (ISO '
                     '20816 '
                     f'zone {worst["zone"]}: {ZONE_TEXT[worst["zone"]]}) on '
                     f'<b>{html.escape(worst["sensor"])}</b> at {run_clock(worst["t_s"])} run '
                     f'time, {_fmt(worst["rpm"], 0)} rpm.')
    agree = head['model_agreement']
    if agree:
        lines.append(f'Model within <b>{agree["median_error_pct"]:+.1f} %</b> (median error of '
                     f'{agree["matched"]} matched critical speeds, '
                     f'{agree["low_error_pct"]:+.1f} to {agree["high_error_pct"]:+.1f} %; '
                     'error = predicted - measured).')
    else:
        lines.append('<b class="bad">No critical speed was matched</b>: no model agreement.')
    flagged = [c for c in doc['critical_speed_comparison'] if c['flags']]
    if flagged:
        lines.append(f'<b class="warn">{len(flagged)} implausible comparison(s)</b>: '
                     + html.escape('; '.join(f'{c["order"]:g}x mode {c["mode_index"]} at '
                                             f'{c["measured_rpm"]:.0f} rpm: {c["flags"][0]}'
                                             for c in flagged)))
    for onset in head['instability_onsets']:
        lines.append(f'<b class="bad">Model unstable above {onset["rpm"]:.0f} rpm</b>: mode '
                     f'{html.escape(onset["mode"])} ({onset["frequency_hz"]:.1f} Hz, '
                     f'{html.escape(onset["mechanism"])}; least damping ratio '
                     f'{onset["min_damping_ratio"]:.2e})'
                     + ('; the run went above it.' if onset['reached'] else '.'))
    quality = head['data_quality']
    lines.append('Data: ' + (html.escape(' '.join(quality)) if quality else
                             'complete (no gaps, no sensor problems, no damage).'))
    tripped = head['alarms_tripped']
    if tripped:
        lines.append('Alarms that tripped: <ul>' + ''.join(
            f'<li class="{a["level"].lower()}"><b>{html.escape(a["source"])}</b> '
            f'{a["level"]} x{a["count"]}, first at {run_clock(a["first_t_s"])}: '
            f'{html.escape(a["message"])}</li>' for a in tripped) + '</ul>')
    else:
        lines.append('No alarm went above OK.')
    unreached = [c for c in crits if c['status'] == 'not reached']
    if unreached:
        lines.insert(1, f'{len(unreached)} of them only predicted, above or below the speeds '
                     'the run covered (not reached): ' + ', '.join(
                         f'{c["predicted_rpm"]:.0f} rpm {c["order"]:g}x'
                         for c in unreached) + '.')
    crits = [c for c in crits if c['status'] != 'not reached']
    table = ''
    if crits:
        table = _table(['critical', 'pred rpm', 'meas rpm', 'margin %', 'required %',
                        'API 684', 'status', 'why / flags'], [
            [c['critical'], _fmt(c['predicted_rpm'], 0), _fmt(c['measured_rpm'], 0),
             _fmt(c['actual_margin_pct']), _fmt(c['required_margin_pct']), c['api684'],
             c['status'], '; '.join(c['flags']) or c['reason'] or '-'] for c in crits],
            ['bad' if c['basis'] == 'measured' else 'warn' for c in crits])
    return ('<div class="box"><h2>Summary</h2><ul class="lead">'
            + ''.join(f'<li>{line}</li>' for line in lines) + '</ul>' + table
            + '<p class="small">Margin: API 684 separation of the critical (measured where it was '
              'seen, else predicted) from the operating range; negative inside it.</p></div>')


def _zone_note(doc):
    """Return the explanation of ISO 20816 zones and passing multipliers, if a state uses them."""
    messages = ' '.join(s['message'] for s in doc['alarms']['final'])
    if 'zone' not in messages:
        return ''
    b, c, d = ISO_20816_ZONES_MM_S
    text = (f'Zones are ISO 20816-3 evaluation zones of the RMS velocity: A below {b} mm/s '
            f'({ZONE_TEXT["A"]}), B to {c} ({ZONE_TEXT["B"]}), C to {d} ({ZONE_TEXT["C"]}), '
            f'D above ({ZONE_TEXT["D"]}). The alert and danger setpoints are the alarm levels; ')
    if 'setpoints x' in messages:
        text += ('"setpoints xN while passing a critical speed" means the speed is inside a '
                 "critical's API 684 margin, where a transient rise is expected, so the "
                 'setpoints are multiplied by N: a level can read "OK ... zone D" because it is '
                 'below the raised setpoints.')
    return f'<p class="small">{html.escape(text)}</p>'


def render_html(doc: dict, figures: dict) -> str:
    """Return report.html text from the summary document and the base64 figures."""
    prov = doc['provenance']
    replay = doc['replay']
    run = doc['headline']['run']
    parts = [f'<h1>Replay report: {html.escape(doc["rig"])}</h1>',
             f'<p>Bag <code>{html.escape(prov["path"])}</code>, started '
             f'{html.escape(run["start"] or "-")}: {run["duration"]} (m:ss) of data replayed in '
             f'{replay["wall_s"]:.1f} s ({replay["real_time_factor"]:.0f}x real time); speeds '
             f'{_fmt(replay["measured_speed_range_rpm"][0], 0)}-'
             f'{_fmt(replay["measured_speed_range_rpm"][1], 0)} rpm; operating range '
             f'{doc["operating_range_rpm"][0]:.0f}-{doc["operating_range_rpm"][1]:.0f} rpm.</p>',
             _summary_box(doc)]
    titles = {'speed': 'Speed and alarm timeline', 'campbell': 'Measured vs predicted Campbell',
              'cascade': 'Cascade of spectra against speed', 'order_map': 'Order map',
              'polar': 'Polar plot 1x'}
    if figures.get('speed'):
        parts.append(f'<h2>{titles["speed"]}</h2>'
                     f'<img alt="speed" src="data:image/png;base64,{figures["speed"]}">')
    if doc['missing']:
        parts.append('<h2>Missing or bad data</h2><ul>' + ''.join(
            f'<li>{html.escape(t)}</li>' for t in doc['missing']) + '</ul>')
    parts.append('<h2>Critical speeds: predicted against measured</h2>')
    parts.append('<p>Error % = 100 (predicted - measured) / measured. Margins (API 684) are '
                 'those of the measured critical against the operating range; the required '
                 'margin follows from the measured AF (half-power method). "time inside" is '
                 'how long the run stayed within that margin. Flagged rows (amber) are '
                 'implausible pairings; "why" says what the data show where nothing was '
                 'measured.</p>')
    parts.append(_table(['order', 'mode', 'pred rpm', 'pred Hz', 'meas rpm', 'meas Hz',
                         'error %', 'pred AF', 'meas AF', 'req margin %', 'actual margin %',
                         'margin ok', 'time inside s', 'status', 'why / flags'],
                        _comparison_rows(doc),
                        ['warn' if c['flags'] else ('bad' if c['margin_ok'] is False else '')
                         for c in doc['critical_speed_comparison']]))
    if doc['unexplained_resonances']:
        parts.append('<h3>Measured resonances no prediction explains</h3>')
        parts.append(_table(['order', 'rpm', 'Hz', 'AF', 'sensor', 'passes'], [
            [f'{m["order"]:g}x', _fmt(m['rpm'], 0), _fmt(m['frequency_hz'], 2),
             _fmt(m['amplification_factor']), m['channel'], ', '.join(m['passes'])]
            for m in doc['unexplained_resonances']]))
    parts.append('<h3>Measured resonances (half-power method)</h3>')
    parts.append(_table(['order', 'rpm', 'Hz', 'AF', 'method', 'disp um', 'phase swing deg',
                         'best sensor', 'per pass (rpm / AF)'], [
        [f'{m["order"]:g}x', _fmt(m['rpm'], 0), _fmt(m['frequency_hz'], 2),
         _fmt(m['amplification_factor']), m['method'], _fmt(m['displacement_um'], 2),
         _fmt(m['phase_change_deg'], 0), m['channel'],
         '; '.join(f'{d}: {p["rpm"]:.0f} / {_fmt(p["af"])}' for d, p in m['passes'].items())]
        for m in doc['measured_resonances']]))
    for key, png in figures.items():
        if png and key != 'speed':
            title = titles.get(key, f'Bode plot {key}')
            parts.append(f'<h2>{html.escape(title)}</h2>'
                         f'<img alt="{html.escape(key)}" src="data:image/png;base64,{png}">')
    alarms = doc['alarms']
    parts.append('<h2>Alarm events</h2>')
    events = [e for e in alarms['events'] if not (e['kind'] == 'level' and e['level'] == 'OK'
                                                  and e['t_s'] <= 0.0)]
    parts.append(_table(['run time', 'source', 'level', 'kind', 'message'], [
        [run_clock(e['t_s']), e['source'], e['level'], e['kind'], e['message']]
        for e in events[:500]], [e['level'].lower() for e in events[:500]]))
    if len(events) > 500:
        parts.append(f'<p>{len(events) - 500} more events in summary.json.</p>')
    parts.append('<h3>Alarm states at the end of the data</h3>')
    parts.append(_table(['source', 'level', 'message'], [
        [s['source'], s['level'], s['message']] for s in alarms['final']],
        [s['level'].lower() for s in alarms['final']]))
    parts.append(_zone_note(doc))
    parts.append('<h2>Provenance</h2>')
    rows = [['bag file', f'{f["name"]} ({f["bytes"]} bytes)'] for f in prov['files']]
    for key in ('config', 'dbc'):
        if key in prov:
            rows.append([f'{key}', f'{prov[key]["path"]} sha256 {prov[key]["sha256"]}'])
    if prov['start_ns'] is not None:
        rows.append(['recorded', f'{wall_clock(prov["start_ns"])} to '
                                 f'{wall_clock(prov["end_ns"])} '
                                 f'({run_clock((prov["end_ns"] - prov["start_ns"]) / NS)}), '
                                 f'{prov["message_count"]} messages'])
    if prov['metadata_error']:
        rows.append(['metadata', prov['metadata_error']])
    rows += [[f'topic {t["topic"]}', f'{t["type"]}: {t["messages"]} messages']
             for t in prov['topics']]
    parts.append(_table(['item', 'value'], rows))
    parts.append('<h2>Counters</h2>' + _counters_html(doc['counters']))
    style = ('body{font-family:sans-serif;margin:2em;max-width:1300px}'
             'table{border-collapse:collapse;font-size:12px;margin:0.5em 0}'
             'td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}'
             'td:last-child{text-align:left}th{background:#eee}img{max-width:100%}'
             '.box{border:2px solid #455a64;border-radius:6px;padding:0.3em 1.2em;'
             'background:#f5f7f8}.lead li{margin:0.35em 0;font-size:15px}'
             '.bad,.error{color:#b71c1c}.warn{color:#8a5a00}.good{color:#1b5e20}'
             'tr.bad td,tr.error td{background:#fdecea;color:inherit}'
             'tr.warn td{background:#fff6e0;color:inherit}.small{font-size:12px;color:#444}')
    return (f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>Replay report '
            f'{html.escape(doc["rig"])}</title><style>{style}</style></head><body>'
            + '\n'.join(parts) + '</body></html>')


def write_report(result: 'ReplayResult', outdir: str | os.PathLike) -> dict:
    """
    Write ``report.html`` and ``summary.json`` of a ReplayResult into ``outdir``.

    Returns the summary document. The directory is created if needed.
    """
    os.makedirs(outdir, exist_ok=True)
    doc = summary(result)
    with open(os.path.join(outdir, 'summary.json'), 'w') as stream:
        json.dump(jsonable(doc), stream, indent=1, allow_nan=False)
    figures = {'speed': speed_alarm_figure(result), 'campbell': campbell_figure(result),
               'cascade': cascade_figure(result)}
    if result.store is not None:
        for order in result.store.orders:
            figures[f'{order:g}x'] = bode_figure(result, order)
    figures['polar'] = polar_figure(result)
    figures['order_map'] = order_map_figure(result)
    with open(os.path.join(outdir, 'report.html'), 'w') as stream:
        stream.write(render_html(doc, figures))
    return doc
