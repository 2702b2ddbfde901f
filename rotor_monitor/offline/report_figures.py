"""
The report's line plots: speed and alarm timeline, Bode and polar plots; PNG encoding.

Each function draws a :class:`matplotlib.figure.Figure` (no pyplot, no
backend switch: the library works in any process and leaves the user's
backend alone) in the fixed layout of
:mod:`~rotor_monitor.offline.report_layout`, or returns None when the run has
no data for it; :func:`png_base64` turns a figure into the base64 PNG the HTML
page embeds (:func:`rgb_png`: the canvas' pixels, rows unfiltered).

* speed against run time with the operating range and only the critical
  speeds the run approached (API 684 margin shaded for those that matter to
  the range), and the alarm timeline (one row per alarm source, by level);
* Bode (displacement amplitude and phase against speed, one speed axis for
  every order) and polar plots of the order tracks (points of a sensor
  quieter than ``POLAR_FLOOR`` of the loudest are left out).
"""
import base64
import io
import math
import struct
from typing import TYPE_CHECKING
import zlib

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogFormatter
from matplotlib.transforms import offset_copy
import numpy as np
from rotor_model.results import CriticalSpeed
from rotor_monitor.analysis.order_store import displacement_amplitude
from rotor_monitor.analysis.order_tracking import DIRECTIONS
from rotor_monitor.analysis.resonance import ResonanceConfig
from rotor_monitor.offline.report_coverage import run_clock, run_seconds
from rotor_monitor.offline.report_layout import (
    across,
    DPI,
    envelope,
    inch_margins,
    legend_width_in,
    pixel_columns,
    report_figure,
    text_width_in,
)
from rotor_monitor.offline.report_speed_maps import data_rpm
from rotor_monitor.offline.report_summary import margin_band_rpm

if TYPE_CHECKING:
    from rotor_monitor.offline.result import ReplayResult

# Alarm timeline colours by level (OK, WARN, ERROR, STALE: records.LEVEL_NAMES order).
LEVEL_COLOURS = ('#4caf50', '#ffb300', '#e53935', '#9e9e9e')
PASS_STYLE = {'run-up': '-', 'coast-down': '--', 'steady': ':'}
# Polar plot: points below this fraction of the loudest sensor's peak displacement are not
# drawn (their phase is noise, a quiet sensor's curve is a tangle).
POLAR_FLOOR = 0.1
# zlib level of the PNGs: 1 is 2x faster than the default 6 and, on the report's flat-coloured
# plots and noisy images, costs about a tenth more bytes.
PNG_COMPRESS_LEVEL = 1
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    """Return one PNG chunk: length, type, data and the CRC of type and data."""
    return struct.pack('>I', len(data)) + kind + data + struct.pack('>I', zlib.crc32(kind + data))


def rgb_png(rgba: np.ndarray, level: int = PNG_COMPRESS_LEVEL) -> bytes:
    """
    Return the PNG (8-bit RGB, alpha dropped) of an image ``rgba`` (rows, columns, 4) uint8.

    Rows unfiltered (filter type 0), deflated at zlib ``level``: PIL tries the
    five PNG filters on every row, which costs more than the deflate itself;
    on the report's flat-coloured plots the files come out about as small.
    """
    rows, columns = rgba.shape[:2]
    lines = np.zeros((rows, 1 + 3 * columns), np.uint8)  # a filter-type byte (0) per row
    lines[:, 1:] = rgba[:, :, :3].reshape(rows, 3 * columns)
    header = struct.pack('>IIBBBBB', columns, rows, 8, 2, 0, 0, 0)  # 8-bit RGB, no interlace
    return (PNG_SIGNATURE + _png_chunk(b'IHDR', header)
            + _png_chunk(b'IDAT', zlib.compress(lines.tobytes(), level))
            + _png_chunk(b'IEND', b''))


def png_base64(fig: Figure, dpi: int = DPI, crop: bool = True) -> str:
    """
    Return a figure as a base64 PNG string at ``dpi`` dots per inch.

    ``crop``: cropped to its content (``bbox_inches='tight'``: one more draw);
    False for a figure laid out to its size (:mod:`report_layout`), drawn once
    and stored as RGB (no alpha: the figures are opaque).
    """
    if crop:
        buffer = io.BytesIO()
        fig.savefig(buffer, format='png', dpi=dpi, bbox_inches='tight',
                    pil_kwargs={'compress_level': PNG_COMPRESS_LEVEL})
        png = buffer.getvalue()
    else:
        canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
        if fig.dpi != dpi:
            fig.set_dpi(dpi)
        canvas.draw()
        png = rgb_png(np.asarray(canvas.buffer_rgba()))
    return base64.b64encode(png).decode('ascii')


class PlainLogFormatter(LogFormatter):
    """
    The ticks a log axis labels by default, in plain numbers (0.1, 1, 10, 20).

    matplotlib's default writes 10^n in mathtext, whose parser costs about half
    a second to build in every process that draws one.
    """

    def __call__(self, x: float, pos: int | None = None) -> str:
        """Return the label of the tick at ``x`` ('' where the default leaves it out)."""
        return f'{x:g}' if super().__call__(x, pos) else ''


def _run_time_axis(ax: Axes) -> None:
    """Label an x axis in run time m:ss."""
    ax.xaxis.set_major_formatter(FuncFormatter(lambda s, _: run_clock(s)[:-2]))
    ax.set_xlabel('run time (m:ss from the start of the data)')


def approached_criticals(result: 'ReplayResult') -> list[CriticalSpeed]:
    """Return the predicted criticals whose API 684 margin band the run's speed entered."""
    return [c for c in result.prediction.critical_speeds
            if result.time_between(*margin_band_rpm(c.rpm, c.required_margin_pct)) > 0]


def _spread_labels(values: list[float], spacing: float) -> list[float]:
    """Return label positions: ``values`` in order, pushed apart by at least ``spacing``."""
    out: list[float] = []
    for v in values:
        out.append(max(v, out[-1] + spacing) if out else v)
    return out


def speed_alarm_figure(result: 'ReplayResult') -> Figure:
    """Return speed against run time with the criticals it approached, and the alarm timeline."""
    t_ns, rpm = result.speed.rows()
    sources = sorted({e.source for e in result.events})
    fig = report_figure(14.4, 4.4 + 0.24 * len(sources))
    # left: the alarm sources' names (7 pt) or the speed axis' ticks and label
    margins = {'left': max(0.85, text_width_in(fig, sources, 7) + 0.2), 'right': 0.2,
               'top': 0.4, 'bottom': 0.6, 'hgap': 0.5}
    fig.subplots_adjust(**inch_margins(fig, 2, 1, **margins))
    ax, ax2 = fig.subplots(2, 1, sharex=True,
                           gridspec_kw={'height_ratios': [3, 1 + 0.15 * len(sources)]})
    t = run_seconds(result, t_ns) if t_ns.size else np.zeros(0)
    speed = rpm[:, 0] if rpm.size else np.zeros(0)
    speed_line, = ax.plot(t, speed, color='k', lw=1.2, label='reference speed')
    low, high = data_rpm(result)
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
    across(ax, 'y', [c.rpm for c in crits], colors=[colour[c.order] for c in crits],
           linewidths=0.8)
    for c in crits:
        seen = concern.get(id(c))
        if seen is not None and seen.measured is not None:
            ax.axhspan(*margin_band_rpm(seen.measured.rpm, seen.required_margin_pct),
                       color=colour[c.order], alpha=0.08, lw=0)
    spacing = 0.035 * (high - low)
    label_rpm = _spread_labels([c.rpm for c in crits], spacing)
    for c, y in zip(crits, label_rpm):
        ax.annotate(f'{c.rpm:.0f} {c.order:g}x m{c.mode_index}', xy=(1.0, c.rpm),
                    xycoords=('axes fraction', 'data'), xytext=(1.005, y),
                    textcoords=('axes fraction', 'data'), fontsize=7, color=colour[c.order],
                    va='center', annotation_clip=False)
    across(ax, 'y', [m.rpm for m in result.resonances], colors='red', linewidths=0.8,
           linestyles='--')
    for o in orders:
        ax.plot([], [], color=colour[o], label=f'predicted {o:g}x critical')
    ax.fill_between([], [], color='0.5', alpha=0.2,
                    label='API 684 margin of a measured critical short of it')
    ax.plot([], [], color='red', ls='--', label='measured critical')
    ax.set_ylim(low, high)
    ax.set_xlim(0.0, max(result.duration_s, 1e-3))
    ax.set_ylabel('speed (rpm)')
    # Title heights given (here and below): matplotlib's automatic title placement measures
    # every tick label of the axes once more.
    ax.set_title(f'Reference speed and the {len(crits)} predicted critical speeds the run '
                 'approached (of ' f'{len(result.prediction.critical_speeds)})', y=1.0)
    # the legend right of the critical speeds' labels (0.85 in wide), the axes narrowed to it
    legend = ax.legend(loc='upper left', bbox_to_anchor=(1.0, 1.0), fontsize=8,
                       bbox_transform=offset_copy(ax.transAxes, fig, x=0.85, y=0.0,
                                                  units='inches'))
    margins['right'] = 0.85 + legend_width_in(fig, legend) + 0.1
    fig.subplots_adjust(**inch_margins(fig, 2, 1, **margins))
    if label_rpm and label_rpm[-1] > high:  # the labels pushed above the axes: room on top
        above = (label_rpm[-1] - high) / (high - low) * ax.get_position().height
        margins['top'] = max(margins['top'], above * fig.get_figheight() + 0.1)
        fig.subplots_adjust(**inch_margins(fig, 2, 1, **margins))
    speed_line.set_data(*envelope(t, speed, pixel_columns(ax)))  # the layout is final
    end = result.duration_s
    for row, source in enumerate(sources):
        level_events = [e for e in result.events if e.source == source and e.kind == 'level']
        spans = []
        for k, e in enumerate(level_events):
            # initial states carry the stamp they were created with (before the data)
            start = max(0.0, run_seconds(result, e.stamp_ns))
            stop = max(0.0, run_seconds(result, level_events[k + 1].stamp_ns)) \
                if k + 1 < len(level_events) else end
            spans.append((start, max(stop - start, end * 1e-3)))
        if spans:  # one artist per row: a long run changes level hundreds of times
            ax2.broken_barh(spans, (row - 0.4, 0.8),
                            color=[LEVEL_COLOURS[e.level] for e in level_events])
        marks = [run_seconds(result, e.stamp_ns) for e in result.events
                 if e.source == source and e.kind != 'level']
        ax2.plot(marks, [row] * len(marks), 'kv', ms=4)
    ax2.set_yticks(range(len(sources)))
    ax2.set_yticklabels(sources, fontsize=7)
    _run_time_axis(ax2)
    ax2.set_title('Alarm timeline (green OK, amber WARN, red ERROR, grey STALE; '
                  'triangles: events)', fontsize=9, y=1.0)
    return fig


def bode_figure(result: 'ReplayResult', order: float) -> Figure | None:
    """Return the Bode plot (displacement, phase) of one order for every sensor, or None."""
    store = result.store
    if store is None or not store.channels:
        return None
    fig = report_figure(11.4, 5.5)
    margins = {'left': 0.8, 'right': 0.2, 'top': 0.35, 'bottom': 0.55, 'hgap': 0.35}
    fig.subplots_adjust(**inch_margins(fig, 2, 1, **margins))
    amp_ax, phase_ax = fig.subplots(2, 1, sharex=True)
    amp_ax.set_yscale('log')
    amp_ax.yaxis.set_major_formatter(PlainLogFormatter())
    amp_ax.yaxis.set_minor_formatter(PlainLogFormatter(labelOnlyBase=False))
    phase_known = store.phase_references == {'tach'}
    for k, name in enumerate(store.channels):
        colour = f'C{k}'
        for direction in DIRECTIONS[:2]:
            rpm, amplitude, vector = store.track(order, name, (direction,))
            if not rpm.size:
                continue
            disp = displacement_amplitude(rpm, order, amplitude) * 1e6
            amp_ax.plot(rpm, disp, color=colour, ls=PASS_STYLE[direction], lw=0.9,
                        label=f'{name} {direction}')
            if phase_known:
                phase_ax.plot(rpm, np.degrees(np.angle(vector)), '.', color=colour, ms=1.5)
    rpm_range = data_rpm(result)
    across(amp_ax, 'x', [c.rpm for c in result.prediction.critical_speeds
                         if math.isclose(c.order, order)
                         and rpm_range[0] <= c.rpm <= rpm_range[1]],
           colors='orange', linewidths=0.7)
    seen = [m for m in result.resonances if math.isclose(m.order, order)]
    across(amp_ax, 'x', [m.rpm for m in seen], colors='red', linewidths=0.8, linestyles='--')
    for m in seen:
        for hp in m.passes.values():
            if math.isfinite(hp.low_rpm) and math.isfinite(hp.high_rpm):
                amp_ax.axvspan(hp.low_rpm, hp.high_rpm, color='red', alpha=0.08)
    amp_ax.plot([], [], color='orange', lw=0.7, label='predicted critical')
    amp_ax.plot([], [], color='red', ls='--', lw=0.8, label='measured (half-power band)')
    amp_ax.set_xlim(*rpm_range)
    amp_ax.set_ylabel('displacement (um peak)')
    amp_ax.set_title(f'Bode plot of order {order:g}x', y=1.0)
    legend = amp_ax.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.0, 1.0),
                           bbox_transform=offset_copy(amp_ax.transAxes, fig, x=0.1, y=0.0,
                                                      units='inches'))
    margins['right'] = 0.1 + legend_width_in(fig, legend) + 0.1
    fig.subplots_adjust(**inch_margins(fig, 2, 1, **margins))
    for line in amp_ax.lines:  # the layout is final: the tracks cut to the axes' pixels
        rpm, disp = line.get_data()
        line.set_data(*envelope(rpm, disp, pixel_columns(amp_ax)))
    phase_ax.set_ylabel('phase (deg)' + ('' if phase_known else ' - no tach angle'))
    phase_ax.set_xlabel('reference speed (rpm)')
    phase_ax.set_ylim(-180, 180)
    return fig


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
                 config: ResonanceConfig = ResonanceConfig()) -> Figure | None:
    """
    Return the polar plot of one order's run-up vectors for every sensor, or None.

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
    fig = report_figure(7.1, 5.7)
    margins = {'left': 0.45, 'right': 0.2, 'top': 0.8, 'bottom': 0.35}
    fig.subplots_adjust(**inch_margins(fig, 1, 1, **margins))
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
                 f'{config.max_phase_step_deg:g} deg (noise){note}', fontsize=9, wrap=True,
                 y=1.07)  # above the 90 deg label
    # the legend right of the angle labels (0.45 in), the axes (square) narrowed to it
    legend = ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.0, 1.0),
                       bbox_transform=offset_copy(ax.transAxes, fig, x=0.45, y=0.0,
                                                  units='inches'))
    margins['right'] = 0.45 + legend_width_in(fig, legend) + 0.1
    fig.subplots_adjust(**inch_margins(fig, 1, 1, **margins))
    return fig
