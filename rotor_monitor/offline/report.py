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
* :mod:`~rotor_monitor.offline.report_canvas` - the figures' canvas, which
  lays out and rasterises each plain text once per process;
* :mod:`~rotor_monitor.offline.report_layout` - the figures' fixed layout
  (each drawn once, at its size) and lines cut to their pixel columns;
* :mod:`~rotor_monitor.offline.report_processes` - the figures drawn as
  PNGs in two processes (a forked child draws part of them);
* :mod:`~rotor_monitor.offline.report_html` - the page and its tables;
* :mod:`~rotor_monitor.offline.report_json` - strict JSON (no NaN).

The figures are drawn on :class:`matplotlib.figure.Figure` objects, never
through pyplot: importing or calling the report changes no global state (the
matplotlib backend of the calling process stays what it was).
"""
from collections.abc import Callable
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
from rotor_monitor.offline.report_processes import figure_pngs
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

# The figures by key; every other key of figure_keys is the Bode plot of an order ('1x').
FIGURES: dict[str, Callable[['ReplayResult'], Figure | None]] = {
    'speed': speed_alarm_figure, 'campbell': campbell_figure, 'cascade': cascade_figure,
    'polar': polar_figure, 'order_map': order_map_figure}


def figure_keys(result: 'ReplayResult') -> list[str]:
    """
    Return the keys of the report's figures, in page order after the tables.

    'speed', 'campbell', 'cascade', one Bode plot per tracked order ('1x', '2x'
    ...), 'polar' (1x), 'order_map'.
    """
    bode = [f'{order:g}x' for order in result.store.orders] if result.store is not None else []
    return ['speed', 'campbell', 'cascade', *bode, 'polar', 'order_map']


def draw_figure(result: 'ReplayResult', key: str) -> Figure | None:
    """Return the report's figure ``key`` (:func:`figure_keys`), ticks fixed to those in view."""
    named = FIGURES.get(key)
    fig = named(result) if named is not None else bode_figure(result, float(key[:-1]))
    if fig is not None:
        ticks_in_view(fig)
    return fig


def draw_figures(result: 'ReplayResult') -> dict[str, Figure | None]:
    """Return the report's figures by key (:func:`figure_keys`; None: no data)."""
    return {key: draw_figure(result, key) for key in figure_keys(result)}


def write_report(result: 'ReplayResult', outdir: str | os.PathLike,
                 parallel: bool = False) -> dict:
    """
    Write ``report.html`` and ``summary.json`` of a ReplayResult into ``outdir``.

    Returns the summary document. The directory is created if needed. With
    ``parallel`` (a replay's ``ReplaySettings.parallel``) the figures are
    drawn in two processes (:mod:`~rotor_monitor.offline.report_processes`):
    the same files, sooner on a machine with a core to spare.
    """
    os.makedirs(outdir, exist_ok=True)
    doc = summary(result)
    with open(os.path.join(outdir, 'summary.json'), 'w') as stream:
        json.dump(jsonable(doc), stream, indent=1, allow_nan=False)
    pngs = figure_pngs(result, figure_keys(result), draw_figure,
                       lambda fig: png_base64(fig, crop=False), parallel)
    left_out = [key for key, png in pngs.items() if png is None]
    if left_out:
        logger.info('report %s: no data for the figure(s) %s', outdir, ', '.join(left_out))
    with open(os.path.join(outdir, 'report.html'), 'w') as stream:
        stream.write(render_html(doc, pngs))
    return doc
