"""
Replay report: a self-contained report.html, summary.json with the same numbers.

:func:`write_report` writes both files of a
:class:`~rotor_monitor.offline.replay.ReplayResult` into a directory. The
parts, one concern per module:

* :mod:`~rotor_monitor.offline.report_summary` - the document of
  summary.json (:func:`summary`) and its summary box (:func:`headline`: the
  API 684 verdict of every critical that matters to the operating range, the
  worst vibration level with its time and sensor, the model agreement,
  data-quality problems and the alarms that tripped); a reason for every
  critical not observed and flags for implausible pairings;
* :mod:`~rotor_monitor.offline.report_coverage` - run time, wall-clock
  time and what data was there or missing;
* :mod:`~rotor_monitor.offline.report_figures` - speed and alarm timeline,
  Bode and polar plots, and the PNG encoding;
* :mod:`~rotor_monitor.offline.report_speed_maps` - measured against
  predicted Campbell diagram, cascade and order map of every sensor, each
  image with a colour bar and its unit, cut to the speeds the run covered;
* :mod:`~rotor_monitor.offline.report_layout` - the figures' fixed layout
  (each drawn once, at its size) and lines cut to their pixel columns;
* :mod:`~rotor_monitor.offline.report_html` - the page and its tables;
* :mod:`~rotor_monitor.offline.report_json` - strict JSON (no NaN).

The figures are drawn on :class:`matplotlib.figure.Figure` objects, never
through pyplot: importing or calling the report changes no global state (the
matplotlib backend of the calling process stays what it was).
"""
import json
import logging
import os
from typing import TYPE_CHECKING

from matplotlib.figure import Figure
from rotor_monitor.offline.report_coverage import coverage_summary, missing_text
from rotor_monitor.offline.report_figures import (
    bode_figure,
    png_base64,
    polar_figure,
    speed_alarm_figure,
)
from rotor_monitor.offline.report_html import render_html
from rotor_monitor.offline.report_json import jsonable
from rotor_monitor.offline.report_layout import ticks_in_view
from rotor_monitor.offline.report_speed_maps import (
    campbell_figure,
    cascade_figure,
    order_map_figure,
)
from rotor_monitor.offline.report_summary import headline, instability_onsets, summary

if TYPE_CHECKING:
    from rotor_monitor.offline.result import ReplayResult

__all__ = ['coverage_summary', 'headline', 'instability_onsets', 'jsonable', 'missing_text',
           'render_html', 'summary', 'write_report']

logger = logging.getLogger(__name__)


def draw_figures(result: 'ReplayResult') -> dict[str, Figure | None]:
    """
    Return the report's figures by key, in page order after the tables (None: no data).

    'speed', 'campbell', 'cascade', one Bode plot per tracked order ('1x', '2x'
    ...), 'polar' (1x), 'order_map'; final, their ticks fixed to those in view.
    """
    figures = {'speed': speed_alarm_figure(result), 'campbell': campbell_figure(result),
               'cascade': cascade_figure(result)}
    if result.store is not None:
        for order in result.store.orders:
            figures[f'{order:g}x'] = bode_figure(result, order)
    figures['polar'] = polar_figure(result)
    figures['order_map'] = order_map_figure(result)
    for fig in figures.values():
        if fig is not None:
            ticks_in_view(fig)
    return figures


def write_report(result: 'ReplayResult', outdir: str | os.PathLike) -> dict:
    """
    Write ``report.html`` and ``summary.json`` of a ReplayResult into ``outdir``.

    Returns the summary document. The directory is created if needed.
    """
    os.makedirs(outdir, exist_ok=True)
    doc = summary(result)
    with open(os.path.join(outdir, 'summary.json'), 'w') as stream:
        json.dump(jsonable(doc), stream, indent=1, allow_nan=False)
    figures = draw_figures(result)
    left_out = [key for key, fig in figures.items() if fig is None]
    if left_out:
        logger.info('report %s: no data for the figure(s) %s', outdir, ', '.join(left_out))
    pngs = {key: None if fig is None else png_base64(fig, crop=False)
            for key, fig in figures.items()}
    with open(os.path.join(outdir, 'report.html'), 'w') as stream:
        stream.write(render_html(doc, pngs))
    return doc
