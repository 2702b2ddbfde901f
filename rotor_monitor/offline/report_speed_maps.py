"""
The report's image plots against speed: measured vs predicted Campbell, cascade, order map.

Each function draws a :class:`matplotlib.figure.Figure` (no pyplot, no
backend switch; :func:`rotor_monitor.offline.report_figures.png_base64` makes
it a PNG) in the fixed layout of :mod:`~rotor_monitor.offline.report_layout`,
or returns None when the run has no data for it. The speed axis is
the run's (:func:`data_rpm`); every image has a colour bar with its unit; an
empty speed bin the run passed through takes the nearest spectrum (a spectrum
spans several bins at a fast ramp), a speed the run never had is masked grey
(:func:`fill_gaps`); the cells are drawn as an image of the axes' pixels
(:func:`cell_image`).
"""
import math
from typing import TYPE_CHECKING

import matplotlib
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import Colormap, Normalize
from matplotlib.figure import Figure
from matplotlib.image import NonUniformImage
from matplotlib.ticker import MaxNLocator
import numpy as np
from rotor_monitor.offline.report_layout import colour_bar, panel_rects, report_figure

if TYPE_CHECKING:
    from rotor_monitor.offline.result import ReplayResult

# Colour of the image plots' masked (no data) bins.
NO_DATA_COLOUR = '#d0d0d0'


def data_rpm(result: 'ReplayResult') -> tuple[float, float]:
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
    n = centres_rpm.size
    if not t_ns.size:
        return np.zeros(n, bool)
    a = rpm[:, 0]
    b = np.r_[a[1:], a[-1]]  # the next sample's speed (the last covers only its own)
    for g0, g1 in result.coverage.speed_gaps.spans:
        across = np.r_[(g0 <= t_ns[1:]) & (t_ns[:-1] <= g1), False]
        b = np.where(across, a, b)
    # sample k covers the centres [max(i - 1, 0), j] around its span [low, high]
    start = np.maximum(np.searchsorted(centres_rpm, np.minimum(a, b)) - 1, 0)
    stop = np.minimum(np.searchsorted(centres_rpm, np.maximum(a, b)) + 1, n)
    depth = np.zeros(n + 1, int)
    np.add.at(depth, start, 1)
    np.add.at(depth, stop, -1)
    return np.cumsum(depth[:n]) > 0


def fill_gaps(values: np.ndarray, occupied: np.ndarray,
              covered: np.ndarray) -> np.ma.MaskedArray:
    """
    Return ``values`` (n_bins, ...) with the empty speed bins filled or masked.

    At a fast ramp a spectrum spans several speed bins, so an empty bin the
    speed passed through (``covered`` (n_bins,)) takes the value of the nearest
    ``occupied`` (n_bins,) bin; the speeds the run did not cover are masked.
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


def _image_cmap(name: str) -> Colormap:
    """Return a colour map with masked bins drawn NO_DATA_COLOUR."""
    return matplotlib.colormaps[name].with_extremes(bad=NO_DATA_COLOUR)


def _cell_edges(centres: np.ndarray) -> np.ndarray:
    """Return ``centres`` (n,) with the outer cell edges added (n + 2,): half a step out."""
    half = np.diff(centres)[[0, -1]] / 2 if centres.size > 1 else np.zeros(2)
    return np.r_[centres[0] - half[0], centres, centres[-1] + half[1]]


def cell_image(ax: Axes, x: np.ndarray, y: np.ndarray, values: np.ma.MaskedArray, *,
               cmap: Colormap, vmin: float, vmax: float) -> NonUniformImage:
    """
    Draw ``values`` (n_y, n_x) as cells centred on ``x`` (n_x,) and ``y`` (n_y,); return the image.

    What ``ax.pcolormesh(x, y, values, shading='nearest')`` draws (each cell
    to the midpoints between its neighbours, the outer ones half a step
    beyond their centre; the limits of ``ax`` set to those edges), as an image
    of the axes' pixels: each pixel takes its nearest cell. A quad mesh of a
    report panel's 27,000-69,000 cells cost more to build and to draw than
    the panel's ~150,000 pixels. ``x`` and ``y`` ascending; the steps may vary
    (the order map's speed bins grow with speed).
    """
    x_edges, y_edges = _cell_edges(np.asarray(x, float)), _cell_edges(np.asarray(y, float))
    # the outer cells repeated on the outer edges: their pixels out to the edge are theirs
    rows = np.r_[0, np.arange(len(y)), len(y) - 1]
    columns = np.r_[0, np.arange(len(x)), len(x) - 1]
    image = NonUniformImage(ax, interpolation='nearest', cmap=cmap,
                            norm=Normalize(vmin=vmin, vmax=vmax))
    cells = np.ma.masked_invalid(np.ma.asarray(values)[np.ix_(rows, columns)])
    # masked cells hold what the data had there (-inf dB of an empty bin): the colour map
    # scales the whole array, so they are set finite (no overflow); they draw as no data
    image.set_data(x_edges, y_edges, np.ma.array(cells.filled(vmin), mask=cells.mask))
    ax.add_image(image)
    ax.set_xlim(x_edges[0], x_edges[-1])
    ax.set_ylim(y_edges[0], y_edges[-1])
    return image


def _campbell_overlay(ax: Axes, result: 'ReplayResult', rpm_range: tuple[float, float]) -> None:
    """Draw the predicted modes, order lines and critical speeds on an (rpm, Hz) axis."""
    camp = result.prediction.campbell
    low, high = rpm_range
    # one collection per kind of line (zorder of a line): an artist each costs as much as
    # the whole set
    flexible = [mode for mode in camp.modes if mode.family != 'rigid']
    if flexible:
        ax.add_collection(LineCollection(
            [np.column_stack([camp.speeds_rpm, mode.frequency_hz]) for mode in flexible],
            colors='white', linewidths=0.8, alpha=0.8, label='predicted modes', zorder=2),
            autolim=False)
    orders = sorted({*camp.orders, *(result.store.orders if result.store else ())})
    if orders:
        ax.add_collection(LineCollection(
            [[(0.0, 0.0), (high, order * high / 60.0)] for order in orders], colors='cyan',
            linewidths=0.6, linestyles='--', alpha=0.7, label='order lines', zorder=2),
            autolim=False)
    for order in orders:
        ax.annotate(f'{order:g}x', (high, order * high / 60.0), color='cyan',
                    fontsize=7, xytext=(2, 0), textcoords='offset points', annotation_clip=True)
    crit = [c for c in result.prediction.critical_speeds if low <= c.rpm <= high]
    ax.scatter([c.rpm for c in crit], [c.frequency_hz for c in crit], s=30,
               facecolors='none', edgecolors='white', label='predicted critical')
    ax.scatter([m.rpm for m in result.resonances], [m.frequency_hz for m in result.resonances],
               marker='*', s=80, color='red', label='measured critical')


def campbell_figure(result: 'ReplayResult') -> Figure:
    """Return the measured-vs-predicted Campbell diagram: spectral peaks on the predictions."""
    cas = result.cascade
    rpm_range = data_rpm(result)
    fig = report_figure(8.2, 5.8)
    # bottom: the speed axis and the legend row under it; right: the colour bar's ticks, label
    ax = fig.add_axes(panel_rects(fig, 1, 1, left=0.7, right=0.75, top=0.35, bottom=0.95,
                                  hgap=0.0, wgap=0.0)[0])
    ax.set_facecolor('#263238')
    if cas.peaks is not None and (cas.peaks >= 2).any():  # cells seen in 2+ spectra
        i, j = np.nonzero(cas.peaks >= 2)
        rpm_c = 0.5 * (cas.edges_rpm[i] + cas.edges_rpm[i + 1])
        hz_c = 0.5 * (cas.peak_edges_hz[j] + cas.peak_edges_hz[j + 1])
        counts = cas.peaks[i, j]
        # yellow-green, apart from the red measured criticals and the cyan order lines
        dots = ax.scatter(rpm_c, hz_c, s=6, c=counts, cmap='summer_r', vmin=2,
                          vmax=max(3, int(counts.max())), label='measured spectral peaks')
        colour_bar(fig, ax, dots, 'spectra with a peak in the cell (count)',
                   ticks=MaxNLocator(integer=True))
    _campbell_overlay(ax, result, rpm_range)
    ax.set_xlim(*rpm_range)
    ax.set_ylim(0, float(cas.peak_edges_hz[-1]))
    ax.set_xlabel('reference speed (rpm)')
    ax.set_ylabel('frequency (Hz)')
    ax.set_title('Campbell diagram: predicted against measured', y=1.0)  # y: no re-measuring
    ax.legend(loc='upper left', bbox_to_anchor=(0.0, -0.12), ncol=5, fontsize=8,
              facecolor='#263238', labelcolor='white')
    return fig


def _mean_db(result: 'ReplayResult', amplitude_sum: np.ndarray, count: np.ndarray,
             centres_rpm: np.ndarray) -> np.ma.MaskedArray:
    """
    Return the mean amplitude per speed bin in dB re 1 m/s^2, gaps filled or masked.

    ``amplitude_sum`` (n_bins, n, n_channels) summed over ``count`` (n_bins,)
    spectra per bin centred at ``centres_rpm`` (n_bins,); see :func:`fill_gaps`.
    """
    keep = count > 0
    mean = np.zeros(amplitude_sum.shape)
    mean[keep] = amplitude_sum[keep] / count[keep][:, None, None]
    return fill_gaps(20 * np.log10(np.maximum(mean, 1e-6)), keep,
                     speed_covered(result, centres_rpm))


def _image_panels(rpm: np.ndarray, y: np.ndarray, db: np.ma.MaskedArray, channels: tuple,
                  cmap: str, panel_height: float,
                  bottom: float = 0.0) -> tuple[Figure, list[Axes]]:
    """
    Return a figure of one image per sensor (two per row) and its panels.

    ``db`` (n_rpm, n_y, n_channels) against ``rpm`` (n_rpm,) and ``y`` (n_y,);
    the colour scale of each panel runs from its 5th percentile to its maximum.
    ``panel_height`` (inches) per row; ``bottom`` (inches) is left free under
    the panels (for a figure legend).
    """
    n = len(channels)
    cols = 2 if n > 1 else 1
    rows = int(math.ceil(n / cols))
    fig = report_figure(7.55 * cols, panel_height * rows + bottom)
    # top: the title and the panels' names; between panels: a colour bar's ticks and label
    # and the next panel's axis labels
    rects = panel_rects(fig, n, cols, left=0.7, right=0.75, top=0.65, bottom=bottom + 0.55,
                        hgap=0.75, wgap=1.4)
    panels = []
    for k, name in enumerate(channels):
        ax = fig.add_axes(rects[k])
        image = db[:, :, k]
        finite = image.compressed()
        low, high = (np.percentile(finite, 5), finite.max()) if finite.size else (-60, 0)
        cells = cell_image(ax, rpm, y, image.T, cmap=_image_cmap(cmap), vmin=low, vmax=high)
        colour_bar(fig, ax, cells, 'amplitude (dB re 1 m/s^2 peak)')
        ax.set_title(name, y=1.0)  # y given: no re-measuring of the tick labels to place it
        ax.set_xlabel('reference speed (rpm)')
        panels.append(ax)
    return fig, panels


def cascade_figure(result: 'ReplayResult') -> Figure | None:
    """Return the cascade of spectra against speed per sensor, Campbell overlaid, or None."""
    cas = result.cascade
    if cas.count is None or cas.amplitude_sum is None or cas.freqs_hz is None \
            or not cas.count.any():
        return None
    centres = 0.5 * (cas.edges_rpm[1:] + cas.edges_rpm[:-1])
    db = _mean_db(result, cas.amplitude_sum, cas.count, centres)
    fig, panels = _image_panels(centres, cas.freqs_hz, db, cas.channels, 'viridis', 4.6,
                                bottom=0.35)
    rpm_range = data_rpm(result)
    for ax in panels:
        _campbell_overlay(ax, result, rpm_range)
        ax.set_xlim(*rpm_range)
        ax.set_ylim(0, float(cas.freqs_hz[-1]))
        ax.set_ylabel('frequency (Hz)')
    handles, labels = panels[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=4, fontsize=8,
               facecolor='#263238', labelcolor='white')
    fig.suptitle('Cascade of spectra against speed; grey: speeds with no spectrum', y=0.995,
                 va='top')
    return fig


def order_map_figure(result: 'ReplayResult') -> Figure | None:
    """Return the order map (order spectrum against speed) of every sensor, or None."""
    om = result.order_map
    if om is None or om.amplitude_sum is None or om.orders is None or (om.count > 0).sum() < 2:
        return None
    first, last = np.flatnonzero(om.count > 0)[[0, -1]]
    db = _mean_db(result, om.amplitude_sum, om.count, om.bins.centres_rpm)[first:last + 1]
    rpm = om.bins.centres_rpm[first:last + 1]
    fig, panels = _image_panels(rpm, om.orders, db, om.channels, 'magma', 4.0)
    for ax in panels:
        ax.set_ylabel('order')
    fig.suptitle('Order map: order spectrum against speed; grey: speeds with no data',
                 y=0.995, va='top')
    return fig
