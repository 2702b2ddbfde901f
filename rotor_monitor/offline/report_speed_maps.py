"""
The report's image plots against speed: measured vs predicted Campbell, cascade, order map.

Each function draws a :class:`matplotlib.figure.Figure` (no pyplot, no
backend switch; :func:`rotor_monitor.offline.report_figures.png_base64` makes
it a PNG) or returns None when the run has no data for it. The speed axis is
the run's (:func:`data_rpm`); every image has a colour bar with its unit; an
empty speed bin the run passed through takes the nearest spectrum (a spectrum
spans several bins at a fast ramp), a speed the run never had is masked grey
(:func:`fill_gaps`).
"""
import math
from typing import TYPE_CHECKING

import matplotlib
from matplotlib.axes import Axes
from matplotlib.colors import Colormap
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
import numpy as np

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


def _campbell_overlay(ax: Axes, result: 'ReplayResult', rpm_range: tuple[float, float]) -> None:
    """Draw the predicted modes, order lines and critical speeds on an (rpm, Hz) axis."""
    camp = result.prediction.campbell
    low, high = rpm_range
    flexible = [mode for mode in camp.modes if mode.family != 'rigid']
    for k, mode in enumerate(flexible):
        ax.plot(camp.speeds_rpm, mode.frequency_hz, color='white', lw=0.8, alpha=0.8,
                label='predicted modes' if k == 0 else None)
    rpm = np.array([0.0, high])
    orders = sorted({*camp.orders, *(result.store.orders if result.store else ())})
    for k, order in enumerate(orders):
        ax.plot(rpm, order * rpm / 60.0, color='cyan', lw=0.6, ls='--', alpha=0.7,
                label='order lines' if k == 0 else None)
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
    fig = Figure(figsize=(10, 6))
    ax = fig.subplots()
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
                  cmap: str, panel_height: float) -> tuple[Figure, list[Axes]]:
    """
    Return a figure of one image per sensor (two per row) and its panels.

    ``db`` (n_rpm, n_y, n_channels) against ``rpm`` (n_rpm,) and ``y`` (n_y,);
    the colour scale of each panel runs from its 5th percentile to its maximum.
    """
    n = len(channels)
    cols = 2 if n > 1 else 1
    rows = int(math.ceil(n / cols))
    fig = Figure(figsize=(7.5 * cols, panel_height * rows), constrained_layout=True)
    axes = fig.subplots(rows, cols, squeeze=False)
    panels = []
    for k, name in enumerate(channels):
        ax = axes[k // cols][k % cols]
        image = db[:, :, k]
        finite = image.compressed()
        low, high = (np.percentile(finite, 5), finite.max()) if finite.size else (-60, 0)
        mesh = ax.pcolormesh(rpm, y, image.T, shading='nearest', cmap=_image_cmap(cmap),
                             vmin=low, vmax=high)
        fig.colorbar(mesh, ax=ax, pad=0.01, label='amplitude (dB re 1 m/s^2 peak)')
        ax.set_title(name)
        ax.set_xlabel('reference speed (rpm)')
        panels.append(ax)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis('off')
    return fig, panels


def cascade_figure(result: 'ReplayResult') -> Figure | None:
    """Return the cascade of spectra against speed per sensor, Campbell overlaid, or None."""
    cas = result.cascade
    if cas.count is None or cas.amplitude_sum is None or cas.freqs_hz is None \
            or not cas.count.any():
        return None
    centres = 0.5 * (cas.edges_rpm[1:] + cas.edges_rpm[:-1])
    db = _mean_db(result, cas.amplitude_sum, cas.count, centres)
    fig, panels = _image_panels(centres, cas.freqs_hz, db, cas.channels, 'viridis', 4.8)
    rpm_range = data_rpm(result)
    for ax in panels:
        _campbell_overlay(ax, result, rpm_range)
        ax.set_xlim(*rpm_range)
        ax.set_ylim(0, float(cas.freqs_hz[-1]))
        ax.set_ylabel('frequency (Hz)')
    handles, labels = panels[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='outside lower center', ncol=4, fontsize=8,
               facecolor='#263238', labelcolor='white')
    fig.suptitle('Cascade of spectra against speed; grey: speeds with no spectrum')
    return fig


def order_map_figure(result: 'ReplayResult') -> Figure | None:
    """Return the order map (order spectrum against speed) of every sensor, or None."""
    om = result.order_map
    if om is None or om.amplitude_sum is None or om.orders is None or (om.count > 0).sum() < 2:
        return None
    first, last = np.flatnonzero(om.count > 0)[[0, -1]]
    db = _mean_db(result, om.amplitude_sum, om.count, om.bins.centres_rpm)[first:last + 1]
    rpm = om.bins.centres_rpm[first:last + 1]
    fig, panels = _image_panels(rpm, om.orders, db, om.channels, 'magma', 4.2)
    for ax in panels:
        ax.set_ylabel('order')
    fig.suptitle('Order map: order spectrum against speed; grey: speeds with no data')
    return fig
