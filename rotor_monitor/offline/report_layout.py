"""
The report figures' fixed layout and line decimation: drawn once, at the pixels shown.

A report figure (:func:`report_figure`) has its own Agg canvas at ``DPI``
(:class:`~rotor_monitor.offline.report_canvas.ReportCanvas`: each distinct
text measured and rasterised once per process) and is laid out by the
function that draws it: margins in inches
(:func:`inch_margins`), widened to the text that varies with the data (tick
labels, legends: :func:`text_width_in`, :func:`legend_width_in`). No layout
engine and no tight bounding box: each costs one more full draw of the figure,
and a report has nine figures to draw per replay.
:func:`envelope` cuts a line series to what the pixel columns of its axes can
show (the lowest and the highest point of every column, so a peak stays);
:func:`across` draws many lines across an axes as one artist.
"""
from collections.abc import Iterable, Sequence
from typing import Any

from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colorbar import Colorbar
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.ticker import NullLocator
import numpy as np
import numpy.typing as npt
from rotor_monitor.offline.report_canvas import ReportCanvas

# Dots per inch of the report's PNGs (the page shows them at their pixel size).
DPI = 90
# The least share of a figure's width (height) its axes keep whatever the margins ask for.
MIN_CELLS = 0.25


def report_figure(width_in: float, height_in: float) -> Figure:
    """Return a figure of ``width_in`` x ``height_in`` inches at DPI with its own ReportCanvas."""
    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    ReportCanvas(fig)
    return fig


def _fitted(size: float, cells: int, edges: tuple[float, float],
            gap: float) -> tuple[float, float, float, float]:
    """
    Return (low edge, high edge, gap, cell) in inches along one side of a figure.

    The margins and gaps shrink in proportion when they would leave the cells
    less than MIN_CELLS of ``size`` (a long sensor name or legend cuts text
    instead of failing the report).
    """
    room = edges[0] + edges[1] + (cells - 1) * gap
    scale = min(1.0, (1.0 - MIN_CELLS) * size / room) if room > 0 else 1.0
    low, high, gap = edges[0] * scale, edges[1] * scale, gap * scale
    return low, high, gap, (size - low - high - (cells - 1) * gap) / cells


def inch_margins(fig: Figure, nrows: int, ncols: int, *, left: float, right: float,
                 top: float, bottom: float, hgap: float = 0.0,
                 wgap: float = 0.0) -> dict[str, float]:
    """
    Return the ``Figure.subplots_adjust`` arguments of a grid with margins and gaps in inches.

    ``nrows`` x ``ncols`` equal cells (the gaps between rows ``hgap``, between
    columns ``wgap``, in inches); see :func:`_fitted` for margins too wide.
    """
    width, height = fig.get_size_inches()
    left, right, wgap, cell_w = _fitted(width, ncols, (left, right), wgap)
    bottom, top, hgap, cell_h = _fitted(height, nrows, (bottom, top), hgap)
    return {'left': left / width, 'right': 1.0 - right / width, 'top': 1.0 - top / height,
            'bottom': bottom / height, 'hspace': hgap / cell_h, 'wspace': wgap / cell_w}


def panel_rects(fig: Figure, n: int, ncols: int, *, left: float, right: float, top: float,
                bottom: float, hgap: float,
                wgap: float) -> list[tuple[float, float, float, float]]:
    """
    Return the rectangles (left, bottom, width, height; figure fractions) of ``n`` panels.

    ``ncols`` panels per row, row by row from the top, in equal cells between
    the margins and gaps (inches) of :func:`inch_margins`.
    """
    nrows = -(-n // ncols)
    width, height = fig.get_size_inches()
    left, _, wgap, cell_w = _fitted(width, ncols, (left, right), wgap)
    _, top, hgap, cell_h = _fitted(height, nrows, (bottom, top), hgap)
    return [((left + (k % ncols) * (cell_w + wgap)) / width,
             1.0 - (top + (k // ncols) * (cell_h + hgap) + cell_h) / height,
             cell_w / width, cell_h / height) for k in range(n)]


def colour_bar(fig: Figure, ax: Axes, mappable: ScalarMappable, label: str, gap: float = 0.3,
               width: float = 0.2, **kwargs: Any) -> Colorbar:
    """
    Return a colour bar of ``mappable`` right of ``ax``, the axes narrowed to make room.

    ``gap`` and ``width`` in inches; ``kwargs`` go to ``Figure.colorbar``. The
    bar's axes is labelled '<colorbar>' like matplotlib's own.
    """
    x, y, w, h = ax.get_position().bounds
    room = (gap + width) / fig.get_figwidth()
    ax.set_position((x, y, w - room, h))
    cax = fig.add_axes((x + w - width / fig.get_figwidth(), y, width / fig.get_figwidth(), h),
                       label='<colorbar>')
    return fig.colorbar(mappable, cax=cax, label=label, **kwargs)


def _renderer(fig: Figure) -> RendererAgg:
    """Return the Agg renderer of a figure (its canvas made an Agg one if it is not)."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    return canvas.get_renderer()


def text_width_in(fig: Figure, texts: Iterable[str], fontsize: float) -> float:
    """Return the width (inches) of the widest of ``texts`` at ``fontsize`` (points), 0 if none."""
    renderer = _renderer(fig)
    prop = FontProperties(size=fontsize)
    return max((renderer.get_text_width_height_descent(t, prop, ismath=False)[0]
                for t in texts), default=0.0) / fig.dpi


def legend_width_in(fig: Figure, legend: Artist) -> float:
    """Return the width (inches) of a legend as it will be drawn."""
    return legend.get_window_extent(_renderer(fig)).width / fig.dpi


def pixel_columns(ax: Axes) -> int:
    """Return the width of an axes in pixels (at least 1)."""
    return max(1, int(round(ax.get_position().width * ax.figure.bbox.width)))


def ticks_in_view(fig: Figure) -> None:
    """
    Fix the ticks of every cartesian axis of ``fig`` to those its locators put in view.

    A locator returns ticks beyond the limits too; matplotlib makes a tick
    (three lines, two texts) for each before it drops them, a third of the
    ticks of the report. Call it when the figure's limits are final.
    """
    for ax in fig.axes:
        if ax.name != 'rectilinear':
            continue
        for axis in (ax.xaxis, ax.yaxis):
            low, high = sorted(axis.get_view_interval())
            for minor in (False, True):
                locator = axis.get_minor_locator() if minor else axis.get_major_locator()
                if isinstance(locator, NullLocator):
                    continue
                axis.set_ticks([v for v in locator() if low <= v <= high], minor=minor)


def across(ax: Axes, axis: str, values: Sequence[float], **style: Any) -> None:
    """
    Draw lines across the whole axes at ``values`` of the data ``axis`` ('x' or 'y').

    Like ``axhline``/``axvline`` for every value, as one LineCollection drawn
    at the lines' zorder (a line artist costs as much to draw as the whole
    collection); ``style`` goes to the collection (colors, linewidths, linestyles).
    """
    if not len(values):
        return
    if axis == 'y':
        segments = [[(0.0, v), (1.0, v)] for v in values]
        transform = ax.get_yaxis_transform()
    else:
        segments = [[(v, 0.0), (v, 1.0)] for v in values]
        transform = ax.get_xaxis_transform()
    ax.add_collection(LineCollection(segments, transform=transform, zorder=2, **style),
                      autolim=False)


def envelope(x: npt.ArrayLike, y: npt.ArrayLike,
             columns: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the points of a line that draw like it on ``columns`` pixel columns.

    ``x`` (n,) ascending, ``y`` (n,). When n > 2 ``columns``, the x range is
    cut into ``columns`` equal columns and each keeps its lowest and its
    highest point, in the order of ``x``: every extreme (a resonance peak, a
    speed dip) stays and at most 2 ``columns`` points are drawn. A NaN counts
    as the highest point of its column (the line shows its gap).
    """
    x = np.asarray(x)
    y = np.asarray(y)
    if x.size <= 2 * columns:
        return x, y
    edges = np.linspace(x[0], x[-1], columns + 1)
    column = np.clip(np.searchsorted(edges, x, side='right') - 1, 0, columns - 1)
    order = np.lexsort((y, column))  # by column, then by y: a column's first is its lowest
    first = np.r_[True, column[order][1:] != column[order][:-1]]
    last = np.r_[first[1:], True]
    keep = np.unique(np.concatenate([order[first], order[last]]))
    return x[keep], y[keep]
