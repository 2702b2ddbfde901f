"""
Campaign trend page: the runs of the catalog against time, and which modes drift.

:func:`trends` reads one rig's runs from a :class:`~rotor_monitor.campaign.catalog.Catalog`
and returns a JSON-ready document; :func:`write_trends` writes it as
``trends.json`` and a self-contained ``trends.html`` (plots embedded as PNG):

* per predicted critical speed (order x mode) the measured rpm of every run
  against run time, with the prediction and its API 684 margin band, and
  the measured against the predicted amplification factor;
* alarm events per run (by level) and the time spent inside each margin;
* data-quality flags per run (stream and speed gaps, sensor problems, a
  damaged bag, what was missing) and the failed bags with their errors;
* a drift verdict per mode: the straight-line fit of measured / predicted
  critical speed (all orders of the mode together) against run time; a
  mode drifts when the fitted change over the campaign exceeds the stated
  tolerance and twice its standard error;
* the parameter a ``rotor-model calibrate`` over the campaign would move:
  of the config's stiffness scales (engine mounts, couplings), the one
  whose eigenvalue sensitivities (:func:`rotor_model.studies.sensitivities`)
  best explain the fitted frequency changes of all measured modes, with the
  change it needs.

Run time is the bag's start time; when runs share one start time (e.g.
simulated bags) the run number in bag-name order is used instead, and the
axis says so.
"""
import datetime as dt
import html
import json
import logging
import math
import os
from pathlib import Path
from typing import Optional

import matplotlib
from matplotlib.figure import Figure
import numpy as np
from rotor_model.errors import RotorModelError
from rotor_model.units import NS
from rotor_monitor.campaign.catalog import Catalog, open_catalog
from rotor_monitor.campaign.catalog_schema import (
    alarm_events,
    critical_comparisons,
    FAILED_STATUS,
    OK_STATUS,
)
from rotor_monitor.offline.report_figures import png_base64
from rotor_monitor.offline.report_html import format_cell, html_table
from rotor_monitor.offline.report_json import jsonable

LEVELS = ('WARN', 'ERROR', 'STALE')
LEVEL_COLOURS = {'WARN': '#ffb300', 'ERROR': '#e53935', 'STALE': '#9e9e9e'}
# A mode's drift counts only when its fitted change is this many standard errors.
DRIFT_SIGMAS = 2.0
MIN_RUNS = 3

logger = logging.getLogger(__name__)


def _run_axis(runs: list) -> tuple:
    """Return (x (n,) of the runs, axis label, is_time): start time in days, else run number."""
    starts = [r['start_ns'] for r in runs]
    if all(s is not None for s in starts) and len(set(starts)) == len(starts):
        t0 = min(starts)
        origin = dt.datetime.fromtimestamp(t0 / NS, dt.timezone.utc)
        return (np.array([(s - t0) / NS / 86400.0 for s in starts]),
                f'run start (days after {origin:%Y-%m-%d %H:%M} UTC)', True)
    return (np.arange(1, len(runs) + 1, dtype=float),
            'run number (the bags share one start time: in bag-name order)', False)


def _line_fit(x: np.ndarray, y: np.ndarray) -> tuple:
    """Return (slope, its standard error) of a least-squares line through (x, y)."""
    if x.size < 2 or np.ptp(x) == 0:
        return math.nan, math.nan
    design = np.column_stack([x, np.ones_like(x)])
    coef, residual, _, _ = np.linalg.lstsq(design, y, rcond=None)
    dof = x.size - 2
    if dof <= 0:
        return float(coef[0]), math.nan
    sigma2 = float(np.sum((design @ coef - y) ** 2)) / dof
    return float(coef[0]), math.sqrt(sigma2 / float(np.sum((x - x.mean()) ** 2)))


def _criticals(runs: list, comparisons: list, x: np.ndarray) -> list:
    """Group the comparison rows by (order, mode): per run measured/predicted rpm and AF."""
    position = {r['id']: i for i, r in enumerate(runs)}
    groups = {}
    for c in comparisons:
        key = (float(c['order']), int(c['mode_index']))
        group = groups.setdefault(key, {
            'order': key[0], 'mode_index': key[1], 'family': c['family'], 'whirl': c['whirl'],
            'points': []})
        group['points'].append({
            'run_id': c['run_id'], 'x': float(x[position[c['run_id']]]),
            'predicted_rpm': c['predicted_rpm'], 'measured_rpm': c['measured_rpm'],
            'predicted_af': c['predicted_af'], 'measured_af': c['measured_af'],
            'error_pct': c['error_pct'], 'required_margin_pct': c['required_margin_pct'],
            'time_within_margin_s': c['time_within_margin_s'], 'status': c['status']})
    out, never = [], []
    for key in sorted(groups):
        group = groups[key]
        group['points'].sort(key=lambda p: p['x'])
        group['measured_runs'] = sum(p['measured_rpm'] is not None for p in group['points'])
        if group['measured_runs']:
            out.append(group)
        else:
            never.append(f'{key[0]:g}x mode {key[1]}')
    if never:
        logger.info('%d predicted critical(s) measured in no run, left out of the trends: %s',
                    len(never), ', '.join(never))
    return out


def _mode_drift(criticals: list, tolerance: float, span: float) -> list:
    """
    Return the drift verdict of every measured mode (all its orders pooled).

    The fitted quantity is measured / predicted critical speed - 1 (the
    relative frequency error); ``change`` its fitted change over ``span``.
    """
    modes = {}
    for c in criticals:
        modes.setdefault(c['mode_index'], []).append(c)
    verdicts = []
    for index in sorted(modes):
        points = [(p['x'], p['measured_rpm'] / p['predicted_rpm'] - 1.0)
                  for c in modes[index] for p in c['points'] if p['measured_rpm'] is not None]
        xs = np.array([p[0] for p in points])
        ys = np.array([p[1] for p in points])
        runs = len(set(xs.tolist()))
        slope, stderr = _line_fit(xs, ys) if runs >= MIN_RUNS else (math.nan, math.nan)
        change = slope * span
        if runs < MIN_RUNS:
            verdict = f'too few runs ({runs} < {MIN_RUNS})'
        elif abs(change) > tolerance and abs(slope) > DRIFT_SIGMAS * stderr:
            verdict = 'drifting ' + ('up' if change > 0 else 'down')
        else:
            verdict = 'stable'
        first = modes[index][0]
        verdicts.append({
            'mode_index': index, 'family': first['family'], 'whirl': first['whirl'],
            'orders': sorted({c['order'] for c in modes[index]}), 'runs': runs,
            'mean_error_pct': 100.0 * float(np.mean(ys)),
            'change_pct': 100.0 * change if math.isfinite(change) else None,
            'change_stderr_pct': 100.0 * stderr * span if math.isfinite(stderr) else None,
            'verdict': verdict, 'drifting': verdict.startswith('drifting'),
            'frequency_hz': float(np.median([p['predicted_rpm'] * c['order'] / 60.0
                                             for c in modes[index] for p in c['points']]))})
    return verdicts


def candidate_parameters(document: dict) -> list:
    """Return the stiffness-scale parameter paths of a rig document: mounts and couplings."""
    paths = [f'bodies.{b["name"]}.mounts.stiffness_scale' for b in document.get('bodies') or []
             if b.get('mounts')]
    paths += [f'couplings.{c["name"]}.stiffness_scale' for c in document.get('couplings') or []]
    return paths


def calibration_suggestion(config_text: str, verdicts: list) -> Optional[dict]:
    """
    Return the stiffness scale a calibrate over the campaign would move, or None.

    Each measured mode is paired with the model mode of its family nearest
    in frequency; for each candidate parameter p the one-parameter least
    squares fit of the modes' fitted relative frequency changes r ≈ s_p δ
    (s_p the normalised sensitivities, δ the relative change of p) is made,
    and the parameter with the smallest residual wins. None when no mode
    drifts.
    """
    if not any(v['drifting'] for v in verdicts):
        return None
    from rotor_model import studies
    document = studies.load_document(config_text)
    paths = candidate_parameters(document)
    if not paths:
        return None
    found, table = studies.sensitivities(document, paths, count=16)
    used = [v for v in verdicts if v['change_pct'] is not None]
    pairs = []
    for v in used:
        same = [i for i, m in enumerate(found) if m.family == v['family']] or \
            list(range(len(found)))
        pairs.append(min(same, key=lambda i: abs(math.log(found[i].frequency_hz
                                                          / v['frequency_hz']))))
    # Frequency ~ sqrt(speed ratio): r is the relative change of frequency (= of critical rpm).
    r = np.array([v['change_pct'] / 100.0 for v in used])
    best = None
    for path in paths:
        s = np.array([table[path][i].normalised for i in pairs])
        if not np.any(np.abs(s) > 1e-6):
            continue
        delta = float(s @ r / (s @ s))
        residual = float(np.linalg.norm(r - s * delta))
        if best is None or residual < best['residual']:
            best = {'parameter': path, 'change_pct': 100.0 * delta, 'residual': residual,
                    'explained_pct': 100.0 * (1.0 - (residual / np.linalg.norm(r)) ** 2)
                    if np.linalg.norm(r) > 0 else 0.0,
                    'sensitivities': {str(v['mode_index']): float(si)
                                      for v, si in zip(used, s)}}
    return best


def trends(catalog: Catalog, rig: str = '', tolerance: float = 0.01) -> dict:
    """
    Return the trend document of one rig's runs in ``catalog`` (a Catalog).

    ``rig`` '' = the rig with the most runs; ``tolerance`` the share of the
    predicted critical speed a mode may move over the campaign before it is
    called drifting. Raises RotorModelError when the catalog has no run of
    the rig.
    """
    every = catalog.runs()
    if not every:
        raise RotorModelError(f'catalog {catalog.url}: no runs yet (run rotor-monitor '
                              'campaign replay or rotor-monitor replay --catalog first)')
    rigs = sorted({r['rig'] for r in every if r['status'] == OK_STATUS})
    if not rig:
        rig = max(rigs, key=lambda name: sum(r['rig'] == name for r in every)) if rigs else ''
    ok = sorted((r for r in every if r['status'] == OK_STATUS and r['rig'] == rig),
                key=lambda r: (r['start_ns'] or 0, r['bag_path']))
    if not ok:
        raise RotorModelError(f'--rig {rig!r}: no replayed run of it in {catalog.url}; rigs: '
                              f'{rigs}')
    failed = [r for r in every if r['status'] == FAILED_STATUS]
    x, label, is_time = _run_axis(ok)
    span = float(np.ptp(x)) if x.size > 1 else 0.0
    ids = [r['id'] for r in ok]
    criticals = _criticals(ok, catalog.rows(critical_comparisons, ids), x)
    events = catalog.rows(alarm_events, ids)
    runs = []
    for r, xi in zip(ok, x):
        counts = {level: sum(e['run_id'] == r['id'] and e['level'] == level for e in events)
                  for level in LEVELS}
        inside = {f'{c["order"]:g}x mode {c["mode_index"]}': p['time_within_margin_s']
                  for c in criticals for p in c['points']
                  if p['run_id'] == r['id'] and p['time_within_margin_s']}
        missing = json.loads(r['missing_json'])
        flags = [text for text, bad in (
            (f'stream gaps {r["stream_gap_s"]:.1f} s', (r['stream_gap_s'] or 0) > 0),
            (f'speed gaps {r["speed_gap_s"]:.1f} s', (r['speed_gap_s'] or 0) > 0),
            (f'sensor problems {r["sensor_problem_s"]:.1f} s', (r['sensor_problem_s'] or 0) > 0),
            (f'damaged: {r["damaged"]}', bool(r['damaged'])))
            if bad] + missing
        runs.append({'run_id': r['id'], 'x': float(xi), 'bag': r['bag_path'],
                     'start_ns': r['start_ns'], 'duration_s': r['duration_s'],
                     'speed_range_rpm': [r['speed_min_rpm'], r['speed_max_rpm']],
                     'config_sha256': r['config_sha256'], 'alarm_counts': counts,
                     'time_within_margin_s': inside, 'quality_flags': flags,
                     'report_dir': r['report_dir'], 'software_version': r['software_version']})
    verdicts = _mode_drift(criticals, tolerance, span)
    configs = {r['config_sha256']: r['config_text'] for r in ok}
    latest = ok[-1]['config_text']
    return jsonable({
        'rig': rig, 'catalog': catalog.url, 'x_label': label, 'x_is_time': is_time,
        'drift_tolerance_pct': 100.0 * tolerance, 'drift_sigmas': DRIFT_SIGMAS,
        'runs': runs, 'criticals': criticals, 'modes': verdicts,
        'calibration': calibration_suggestion(latest, verdicts),
        'configs': len(configs),
        'failed': [{'bag': r['bag_path'], 'error': r['error']} for r in failed],
        'data_hours': sum(r['duration_s'] or 0.0 for r in ok) / 3600.0})


def critical_figure(doc: dict, critical: dict) -> Figure:
    """Return the figure of one critical: measured rpm vs run time with band, and AF."""
    pts = critical['points']
    x = np.array([p['x'] for p in pts])
    pred = np.array([p['predicted_rpm'] for p in pts])
    # The margin belongs to the prediction; a run that missed the critical does not say it.
    known = [p['required_margin_pct'] for p in pts if p['required_margin_pct'] is not None]
    margin = np.full(x.size, max(known, default=0.0) / 100.0)
    meas = np.array([np.nan if p['measured_rpm'] is None else p['measured_rpm'] for p in pts])
    fig = Figure(figsize=(11, 2.8))
    ax, af = fig.subplots(1, 2, gridspec_kw={'width_ratios': [2, 1]})
    ax.fill_between(x, pred * (1 - margin), pred * (1 + margin), color='#ffcc80', alpha=0.5,
                    step='mid', label='required margin (API 684)')
    ax.plot(x, pred, '-', color='#e65100', drawstyle='steps-mid', label='predicted')
    ax.plot(x, meas, 'o', color='#1565c0', label='measured')
    mode = next(m for m in doc['modes'] if m['mode_index'] == critical['mode_index'])
    ax.set_title(f'{critical["order"]:g}x mode {critical["mode_index"]} {critical["family"]} '
                 f'{critical["whirl"]}: {mode["verdict"]}', fontsize=10)
    ax.set_xlabel(doc['x_label'])
    ax.set_ylabel('critical speed (rpm)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.0, 1.0))
    af.plot(x, [p['predicted_af'] for p in pts], '-', color='#e65100', drawstyle='steps-mid',
            label='predicted')
    af.plot(x, [np.nan if p['measured_af'] is None else p['measured_af'] for p in pts], 's',
            color='#1565c0', label='measured')
    af.set_xlabel(doc['x_label'].split(' (')[0])
    af.set_ylabel('amplification factor')
    af.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def runs_figure(doc: dict) -> Figure:
    """Return the figure of alarm events per run (stacked by level) and time inside margins."""
    runs = doc['runs']
    x = np.arange(len(runs))
    labels = [f'{r["x"]:g}' for r in runs]
    fig = Figure(figsize=(11, 5))
    ax, tm = fig.subplots(2, 1, sharex=True)
    bottom = np.zeros(len(runs))
    for level in LEVELS:
        n = np.array([r['alarm_counts'][level] for r in runs], float)
        ax.bar(x, n, bottom=bottom, color=LEVEL_COLOURS[level], label=level)
        bottom += n
    ax.set_ylabel('alarm events')
    ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.0, 1.0))
    ax.grid(alpha=0.3, axis='y')
    names = sorted({k for r in runs for k in r['time_within_margin_s']})
    bottom = np.zeros(len(runs))
    colours = matplotlib.colormaps['tab20'](np.linspace(0, 1, max(len(names), 1)))
    for name, colour in zip(names, colours):
        t = np.array([r['time_within_margin_s'].get(name) or 0.0 for r in runs])
        tm.bar(x, t, bottom=bottom, color=colour, label=name)
        bottom += t
    tm.set_ylabel('time inside margins (s)')
    tm.set_xticks(x, labels)
    tm.set_xlabel(doc['x_label'])
    tm.grid(alpha=0.3, axis='y')
    if names:
        tm.legend(fontsize=7, ncol=2, loc='upper left', bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    return fig


def drift_figure(doc: dict) -> Figure:
    """Return the figure of every measured mode's critical speed error against run time."""
    fig = Figure(figsize=(11, 3.5))
    ax = fig.subplots()
    tol = doc['drift_tolerance_pct']
    tab10 = matplotlib.colormaps['tab10']
    for mode, colour in zip(doc['modes'], tab10(np.arange(len(doc['modes'])) % 10)):
        pts = [(p['x'], 100.0 * (p['measured_rpm'] / p['predicted_rpm'] - 1.0))
               for c in doc['criticals'] if c['mode_index'] == mode['mode_index']
               for p in c['points'] if p['measured_rpm'] is not None]
        if not pts:
            continue
        xs, ys = np.array(pts).T
        # Every order's point, and a line through each run's mean over the orders.
        ax.plot(xs, ys, 'o', color=colour, ms=3, alpha=0.6)
        runs = np.unique(xs)
        ax.plot(runs, [ys[xs == x].mean() for x in runs], '-' if mode['drifting'] else ':',
                marker='o', color=colour, ms=5,
                label=f'mode {mode["mode_index"]} {mode["family"]}: {mode["verdict"]}')
    ax.axhline(0.0, color='k', lw=0.8)
    ax.set_xlabel(doc['x_label'])
    ax.set_ylabel('measured / predicted - 1 (%)')
    ax.set_title(f'Critical speed error per mode (drift: fitted change > {tol:g} % over the '
                 f'campaign and > {doc["drift_sigmas"]:g} standard errors)', fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    return fig


def render_html(doc: dict, figures: dict) -> str:
    """Return the self-contained trend page of ``doc`` with base64 PNG ``figures``."""
    def img(name: str) -> str:
        return f'<img alt="{html.escape(name)}" src="data:image/png;base64,{figures[name]}">'

    parts = [f'<h1>Campaign trends: {html.escape(doc["rig"])}</h1>',
             f'<p>{len(doc["runs"])} runs ({doc["data_hours"]:.2f} h of data, '
             f'{doc["configs"]} config version(s)), {len(doc["failed"])} failed bags; catalog '
             f'<code>{html.escape(doc["catalog"])}</code>. Drift tolerance '
             f'{doc["drift_tolerance_pct"]:g} % of the predicted critical speed over the '
             'campaign.</p>', '<h2>Drift verdict per mode</h2>']
    parts.append(html_table(
        ['mode', 'family', 'orders', 'runs', 'mean error %', 'change over campaign %',
         '± std err %', 'verdict'],
        [[m['mode_index'], m['family'], ', '.join(f'{o:g}x' for o in m['orders']), m['runs'],
          format_cell(m['mean_error_pct'], 2), format_cell(m['change_pct'], 2),
          format_cell(m['change_stderr_pct'], 2), m['verdict']] for m in doc['modes']]))
    cal = doc['calibration']
    if cal:
        parts.append(f'<p><b>A <code>rotor-model calibrate</code> over the campaign would move '
                     f'<code>{html.escape(cal["parameter"])}</code> by '
                     f'{cal["change_pct"]:+.1f} %</b> (explains {cal["explained_pct"]:.0f} % of '
                     'the fitted frequency changes of the measured modes).</p>')
    else:
        parts.append('<p>No mode drifts beyond the tolerance: no calibration suggested.</p>')
    parts.append(img('drift'))
    parts.append('<h2>Measured vs predicted critical speeds</h2>')
    parts.extend(img(f'critical_{i}') for i in range(len(doc['criticals'])))
    parts.append('<h2>Alarms and time inside margins per run</h2>' + img('runs'))
    parts.append('<h2>Runs and data quality</h2>')
    parts.append(html_table(
        [doc['x_label'].split(' (')[0], 'bag', 'duration s', 'speed range rpm', 'WARN',
         'ERROR', 'STALE', 'data-quality flags'],
        [[f'{r["x"]:g}', os.path.basename(r['bag'].rstrip('/')), format_cell(r['duration_s']),
          f'{format_cell(r["speed_range_rpm"][0], 0)}-{format_cell(r["speed_range_rpm"][1], 0)}',
          *[r['alarm_counts'][level] for level in LEVELS],
          '; '.join(r['quality_flags']) or 'none'] for r in doc['runs']]))
    if doc['failed']:
        parts.append('<h2>Failed bags</h2>' + html_table(
            ['bag', 'error'], [[f['bag'], f['error']] for f in doc['failed']]))
    style = ('body{font-family:sans-serif;margin:2em;max-width:1300px}'
             'table{border-collapse:collapse;font-size:12px;margin:0.5em 0}'
             'td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}'
             'th{background:#eee}img{max-width:100%;display:block;margin:0.3em 0}')
    return (f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>Campaign trends '
            f'{html.escape(doc["rig"])}</title><style>{style}</style></head><body>'
            + '\n'.join(parts) + '</body></html>')


def write_trends(catalog: str, out_dir: str, rig: str = '',
                 tolerance: float = 0.01) -> list[str]:
    """Write trends.json and trends.html of a ``--catalog`` into ``out_dir``; return the paths."""
    with open_catalog(catalog) as opened:
        doc = trends(opened, rig, tolerance)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = {'drift': png_base64(drift_figure(doc)), 'runs': png_base64(runs_figure(doc))}
    for i, critical in enumerate(doc['criticals']):
        figures[f'critical_{i}'] = png_base64(critical_figure(doc, critical))
    paths = [out / 'trends.json', out / 'trends.html']
    for path, text in zip(paths, (json.dumps(doc, indent=1, allow_nan=False),
                                  render_html(doc, figures))):
        partial = path.with_name(path.name + '.partial')
        partial.write_text(text)
        os.replace(partial, path)
    return [str(p) for p in paths]
