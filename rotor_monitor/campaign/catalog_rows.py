"""
What of a replay summary the run catalog stores: summary document -> table rows.

The summary is :func:`rotor_monitor.offline.report.summary` (after
``jsonable``: NaN as None); the tables are
:mod:`rotor_monitor.campaign.catalog_schema`.
"""
import datetime as dt
from importlib.metadata import PackageNotFoundError, version
import json
import math
from typing import Any, Optional, TYPE_CHECKING

from rotor_monitor.campaign.catalog_schema import (
    alarm_events,
    critical_comparisons,
    FAILED_STATUS,
    measured_resonances,
    OK_STATUS,
    predicted_criticals,
)
from sqlalchemy import Table

if TYPE_CHECKING:
    from rotor_monitor.campaign.catalog import RunKey


def software_version() -> str:
    """Return the installed rotor_monitor version ('unknown' when not installed)."""
    try:
        return version('rotor_monitor')
    except PackageNotFoundError:
        return 'unknown'


def _num(value: Any) -> Optional[float]:
    """Return a finite float, or None (JSON null, NaN, missing)."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def run_row(key: 'RunKey', doc: Optional[dict], error: str, report_dir: str) -> dict[str, Any]:
    """Return the ``runs`` row of a replay summary ``doc`` (None for a failed run)."""
    row = {'bag_sha256': key.bag_sha256, 'config_sha256': key.config_sha256,
           'status': FAILED_STATUS if doc is None else OK_STATUS, 'error': error,
           'bag_path': key.bag_path, 'config_path': key.config_path,
           'config_text': key.config_text, 'params_text': key.params_text,
           'software_version': software_version(), 'report_dir': report_dir,
           'written_at': dt.datetime.now(dt.timezone.utc), 'rig': '', 'start_ns': None,
           'end_ns': None, 'duration_s': None, 'speed_min_rpm': None, 'speed_max_rpm': None,
           'wall_s': None, 'stream_gap_s': None, 'speed_gap_s': None,
           'sensor_problem_s': None, 'damaged': '', 'missing_json': '[]',
           'counters_json': '{}'}
    if doc is None:
        return row
    prov, rep, cov = doc['provenance'], doc['replay'], doc['coverage']
    low, high = (rep.get('measured_speed_range_rpm') or [None, None])[:2]
    row.update(
        rig=doc['rig'], start_ns=prov.get('start_ns'), end_ns=prov.get('end_ns'),
        duration_s=_num(rep['data_s']), speed_min_rpm=_num(low), speed_max_rpm=_num(high),
        wall_s=_num(rep['wall_s']), stream_gap_s=_num(cov['stream_gap_total_s']),
        speed_gap_s=_num(cov['speed_gap_total_s']),
        sensor_problem_s=sum(kind['total_s'] for problems in cov['sensor_problems'].values()
                             for kind in problems.values()),
        damaged=cov.get('damaged') or '', missing_json=json.dumps(doc['missing']),
        counters_json=json.dumps(doc['counters']))
    return row


def child_rows(run_id: int, doc: dict) -> dict[Table, list[dict[str, Any]]]:
    """Return {table: [rows]} of a replay summary ``doc``."""
    paired = {(round(c['order'], 6), round(c['measured_rpm'], 3))
              for c in doc['critical_speed_comparison'] if c.get('measured_rpm') is not None}
    return {
        predicted_criticals: [
            {'run_id': run_id, 'order': c['order'], 'mode_index': c['mode_index'],
             'family': c['family'], 'whirl': c['whirl'], 'rpm': c['rpm'],
             'frequency_hz': c['frequency_hz'], 'damping_ratio': _num(c.get('damping_ratio')),
             'amplification_factor': _num(c.get('amplification_factor')),
             'required_margin_pct': _num(c.get('required_margin_pct')),
             'actual_margin_pct': _num(c.get('actual_margin_pct'))}
            for c in doc['predicted_critical_speeds']],
        critical_comparisons: [
            {'run_id': run_id, 'order': c['order'], 'mode_index': c['mode_index'],
             'family': c['family'], 'whirl': c['whirl'], 'status': c['status'],
             'predicted_rpm': c['predicted_rpm'], 'predicted_af': _num(c.get('predicted_af')),
             'measured_rpm': _num(c.get('measured_rpm')),
             'measured_af': _num(c.get('measured_af')), 'error_pct': _num(c.get('error_pct')),
             'required_margin_pct': _num(c.get('required_margin_pct')),
             'actual_margin_pct': _num(c.get('actual_margin_pct')),
             'margin_ok': c.get('margin_ok'),
             'time_within_margin_s': _num(c.get('time_within_margin_s'))}
            for c in doc['critical_speed_comparison']],
        measured_resonances: [
            {'run_id': run_id, 'order': m['order'], 'rpm': m['rpm'],
             'frequency_hz': m['frequency_hz'],
             'amplification_factor': _num(m.get('amplification_factor')),
             'channel': m.get('channel') or '', 'method': m.get('method') or '',
             'paired': (round(m['order'], 6), round(m['rpm'], 3)) in paired}
            for m in doc['measured_resonances']],
        alarm_events: [
            {'run_id': run_id, 't_s': e['t_s'], 'source': e['source'], 'level': e['level'],
             'kind': e['kind'], 'message': e['message']}
            for e in doc['alarms']['events']],
    }
