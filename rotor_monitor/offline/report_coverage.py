"""
Run time and data coverage of a replay: what was there, what was missing, in words.

Times in the report are run time, seconds from the first item of the data
(:func:`run_seconds`), shown as ``m:ss.s`` (:func:`run_clock`); a wall-clock
time is ISO 8601 UTC with the local time beside it (:func:`wall_clock`).
:func:`coverage_summary` is the ``coverage`` part of summary.json and
:func:`missing_text` its sentences for the reader.
"""
from datetime import datetime, timezone
from typing import Any, TYPE_CHECKING

import numpy as np
from rotor_model.units import NS
from rotor_monitor.offline.report_json import finite

if TYPE_CHECKING:
    from rotor_monitor.offline.result import ReplayResult
    from rotor_monitor.offline.series import Intervals


def run_seconds(result: 'ReplayResult', stamp_ns: int | np.ndarray) -> float | np.ndarray:
    """Return a time (ns, scalar or array) as seconds from the first item of the replay."""
    first = result.coverage.first_ns or 0
    return (stamp_ns - first) / NS


def _intervals(result: 'ReplayResult', intervals: 'Intervals') -> list[dict]:
    """Return merged Intervals as [{start_s, end_s}] from the start of the data."""
    return [{'start_s': run_seconds(result, a), 'end_s': run_seconds(result, b)}
            for a, b in intervals.spans]


def _span(result: 'ReplayResult', first_ns: int | None,
          last_ns: int | None) -> list[float] | None:
    """Return [first, last] (s of run time) of a stream, None when it never came."""
    if first_ns is None or last_ns is None:
        return None
    return [float(run_seconds(result, first_ns)), float(run_seconds(result, last_ns))]


def run_clock(seconds: float | None) -> str:
    """Return a run time (s from the start of the data) as 'm:ss.s' ('-' for None/NaN)."""
    value = finite(seconds)
    if value is None:
        return '-'
    sign = '-' if value < 0 else ''
    minutes, rest = divmod(abs(value), 60.0)
    return f'{sign}{int(minutes)}:{rest:04.1f}'


def wall_clock(stamp_ns: int) -> str:
    """Return an epoch time (ns) as ISO 8601 UTC with the local time beside it."""
    utc = datetime.fromtimestamp(stamp_ns / NS, tz=timezone.utc)
    local = utc.astimezone()
    return (f'{utc.isoformat(timespec="seconds").replace("+00:00", "Z")} '
            f'({local.isoformat(timespec="seconds")} local)')


def coverage_summary(result: 'ReplayResult') -> dict:
    """Return the data coverage (what was there, what was missing) as a dict, times in s."""
    c = result.coverage
    prov = result.provenance
    out: dict[str, Any] = {
        'data_start_s': 0.0, 'data_end_s': result.duration_s,
        'vibration_blocks': c.blocks, 'speed_samples': c.speed_samples,
        'vibration_span_s': _span(result, c.vibration_first_ns, c.vibration_last_ns),
        'speed_span_s': _span(result, c.speed_first_ns, c.speed_last_ns),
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
        out['metadata_end_s'] = run_seconds(result, prov['end_ns'])
        out['missing_end_s'] = max(0.0, (prov['end_ns'] - c.last_ns) / NS)
    return out


def missing_text(result: 'ReplayResult') -> list[str]:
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
