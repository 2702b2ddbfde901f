"""
The report page: report.html, one self-contained file that can be mailed or archived.

:func:`render_html` lays out the summary box first (the verdicts of
:func:`rotor_monitor.offline.report_summary.headline`), the speed and alarm
timeline, what data was missing, then the tables (predicted vs measured
critical speeds with error %, AF, API 684 margins, time inside the margin,
why a critical was not observed and flags for implausible pairings;
resonances no prediction explains; alarm events; final alarm states with the
ISO 20816 zones explained; model and bag provenance; counters by kind) and
every figure as a base64 PNG. :func:`html_table` and :func:`format_cell` are
the table helpers the campaign trend page shares.
"""
from collections.abc import Sequence
import html

from rotor_model.units import NS
from rotor_monitor.alarms import ISO_20816_ZONES_MM_S
from rotor_monitor.offline.report_coverage import run_clock, wall_clock
from rotor_monitor.offline.report_json import finite

ZONE_TEXT = {'A': 'newly commissioned', 'B': 'unrestricted long-term operation',
             'C': 'restricted operation', 'D': 'vibration may cause damage'}


def html_table(headers: Sequence[object], rows: Sequence[Sequence[object]],
               classes: Sequence[str] | None = None) -> str:
    """Return an HTML table (cells escaped); ``classes`` optional CSS class per row."""
    head = ''.join(f'<th>{html.escape(str(h))}</th>' for h in headers)
    classes = classes or [''] * len(rows)
    body = ''.join((f'<tr class="{cls}">' if cls else '<tr>')
                   + ''.join(f'<td>{html.escape(str(c))}</td>' for c in row) + '</tr>'
                   for row, cls in zip(rows, classes))
    return f'<table><tr>{head}</tr>{body}</table>'


def format_cell(value: object, digits: int = 1) -> str:
    """Return a number for a table cell with ``digits`` decimals ('-' for None/NaN)."""
    value = finite(value)
    return '-' if value is None else f'{value:.{digits}f}'


def _comparison_rows(doc: dict) -> list[list]:
    """Rows of the predicted-vs-measured critical speed table."""
    rows = []
    for c in doc['critical_speed_comparison']:
        ok = {True: 'yes', False: 'NO', None: '-'}[c['margin_ok']]
        note = '; '.join(c['flags']) or c['reason']
        rows.append([f'{c["order"]:g}x', f'{c["mode_index"]} {c["family"]} {c["whirl"]}',
                     format_cell(c['predicted_rpm'], 0),
                     format_cell(c['predicted_frequency_hz'], 2),
                     format_cell(c['measured_rpm'], 0), format_cell(c['measured_frequency_hz'], 2),
                     format_cell(c['error_pct'], 2), format_cell(c['predicted_af']),
                     format_cell(c['measured_af']), format_cell(c['required_margin_pct']),
                     format_cell(c['actual_margin_pct']), ok,
                     format_cell(c['time_within_margin_s']), c['status'], note])
    return rows


def flatten_counters(counters: dict, prefix: str = '') -> list[tuple[str, str, object]]:
    """Return nested counters as (kind, name, value) rows, the kind being the top-level key."""
    rows: list[tuple[str, str, object]] = []
    for key, value in counters.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            rows += flatten_counters(value, name)
        else:
            kind, _, rest = name.partition('.')
            rows.append((kind, rest or kind, value))
    return rows


def _counters_html(counters: dict) -> str:
    """Return the counters as a table grouped by kind, zero and empty entries folded."""
    rows = flatten_counters(counters)
    shown = [r for r in rows if r[2] not in (0, '', None, [], False)]
    zero = [f'{k}.{n}' if n != k else k for k, n, v in rows if v in (0, '', None, [], False)]
    out = html_table(['kind', 'counter', 'value'], [[k, n, v] for k, n, v in shown])
    if zero:
        out += (f'<details><summary>{len(zero)} counters are zero</summary><p class="small">'
                + html.escape(', '.join(zero)) + '</p></details>')
    return out


def _summary_box(doc: dict) -> str:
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
                     f'time, {format_cell(worst["rpm"], 0)} rpm.')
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
        table = html_table(['critical', 'pred rpm', 'meas rpm', 'margin %', 'required %',
                            'API 684', 'status', 'why / flags'], [
            [c['critical'], format_cell(c['predicted_rpm'], 0), format_cell(c['measured_rpm'], 0),
             format_cell(c['actual_margin_pct']), format_cell(c['required_margin_pct']),
             c['api684'], c['status'], '; '.join(c['flags']) or c['reason'] or '-']
            for c in crits],
            ['bad' if c['basis'] == 'measured' else 'warn' for c in crits])
    return ('<div class="box"><h2>Summary</h2><ul class="lead">'
            + ''.join(f'<li>{line}</li>' for line in lines) + '</ul>' + table
            + '<p class="small">Margin: API 684 separation of the critical (measured where it was '
              'seen, else predicted) from the operating range; negative inside it.</p></div>')


def _zone_note(doc: dict) -> str:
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


def render_html(doc: dict, figures: dict[str, str | None]) -> str:
    """
    Return report.html text from the summary document and the base64 PNG figures.

    ``doc`` is :func:`rotor_monitor.offline.report_summary.summary`; ``figures`` maps
    'speed', 'campbell', 'cascade', '<order>x' (Bode), 'polar', 'order_map' to a
    PNG (None: not drawn), in the order the page shows them after the tables.
    """
    prov = doc['provenance']
    replay = doc['replay']
    run = doc['headline']['run']
    parts = [f'<h1>Replay report: {html.escape(doc["rig"])}</h1>',
             f'<p>Bag <code>{html.escape(prov["path"])}</code>, started '
             f'{html.escape(run["start"] or "-")}: {run["duration"]} (m:ss) of data replayed in '
             f'{replay["wall_s"]:.1f} s ({replay["real_time_factor"]:.0f}x real time); speeds '
             f'{format_cell(replay["measured_speed_range_rpm"][0], 0)}-'
             f'{format_cell(replay["measured_speed_range_rpm"][1], 0)} rpm; operating range '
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
    parts.append(html_table(['order', 'mode', 'pred rpm', 'pred Hz', 'meas rpm', 'meas Hz',
                             'error %', 'pred AF', 'meas AF', 'req margin %', 'actual margin %',
                             'margin ok', 'time inside s', 'status', 'why / flags'],
                            _comparison_rows(doc),
                            ['warn' if c['flags'] else ('bad' if c['margin_ok'] is False else '')
                             for c in doc['critical_speed_comparison']]))
    if doc['unexplained_resonances']:
        parts.append('<h3>Measured resonances no prediction explains</h3>')
        parts.append(html_table(['order', 'rpm', 'Hz', 'AF', 'sensor', 'passes'], [
            [f'{m["order"]:g}x', format_cell(m['rpm'], 0), format_cell(m['frequency_hz'], 2),
             format_cell(m['amplification_factor']), m['channel'], ', '.join(m['passes'])]
            for m in doc['unexplained_resonances']]))
    parts.append('<h3>Measured resonances (half-power method)</h3>')
    parts.append(html_table(['order', 'rpm', 'Hz', 'AF', 'method', 'disp um', 'phase swing deg',
                             'best sensor', 'per pass (rpm / AF)'], [
        [f'{m["order"]:g}x', format_cell(m['rpm'], 0), format_cell(m['frequency_hz'], 2),
         format_cell(m['amplification_factor']), m['method'], format_cell(m['displacement_um'], 2),
         format_cell(m['phase_change_deg'], 0), m['channel'],
         '; '.join(f'{d}: {p["rpm"]:.0f} / {format_cell(p["af"])}'
                   for d, p in m['passes'].items())]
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
    parts.append(html_table(['run time', 'source', 'level', 'kind', 'message'], [
        [run_clock(e['t_s']), e['source'], e['level'], e['kind'], e['message']]
        for e in events[:500]], [e['level'].lower() for e in events[:500]]))
    if len(events) > 500:
        parts.append(f'<p>{len(events) - 500} more events in summary.json.</p>')
    parts.append('<h3>Alarm states at the end of the data</h3>')
    parts.append(html_table(['source', 'level', 'message'], [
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
    parts.append(html_table(['item', 'value'], rows))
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
