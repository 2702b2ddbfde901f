"""
The test-cell dashboard's layout (a Rerun blueprint): tabs that fill the window, no legend on data.

Rerun 0.41 draws a plot legend inside the plot area (one of its corners),
and a run's curves can reach any corner, so no plot here shows one: a
single-series plot is named by its title, and a multi-series plot's title
names the colour of each series, which the blueprint fixes (overrides) from
:data:`SERIES_COLOURS` — one colour per sensor, or per order, the same in
every panel. Every panel has at least half the window's width and a third of
its height (readable at 1400 px): sensors and orders get a grid of panels,
not one crowded plot. Entity paths are the ones :mod:`rerun_view` logs.
"""
from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.visualizers import Visualizer

# (name said in titles, sRGB): matplotlib's tab10, told apart by name.
SERIES_COLOURS = (
    ('blue', (31, 119, 180)), ('orange', (255, 127, 14)), ('green', (44, 160, 44)),
    ('red', (214, 39, 40)), ('purple', (148, 103, 189)), ('brown', (140, 86, 75)),
    ('pink', (227, 119, 194)), ('grey', (127, 127, 127)), ('olive', (188, 189, 34)),
    ('cyan', (23, 190, 207)))
HIDDEN = rrb.PlotLegend(visible=False)
TAB_NAMES = ('Overview', 'Orders', 'Campbell', 'Waterfalls', 'Signals')


def order_name(order: float) -> str:
    """Return an order's name in entity paths and titles: 0.5 -> '0.5x'."""
    return f'{order:g}x'


def colours(names: Sequence[str]) -> list[tuple[str, str, tuple[int, int, int]]]:
    """Return (name, colour name, sRGB) for each series name, cycling SERIES_COLOURS."""
    return [(name, *SERIES_COLOURS[i % len(SERIES_COLOURS)]) for i, name in enumerate(names)]


def titled(what: str, series: Sequence[tuple]) -> str:
    """Return ``what`` followed by each series' colour: 'what: pb_y blue, pb_z orange'."""
    if not series:
        return what
    return f'{what}: ' + ', '.join(f'{name} {colour}' for name, colour, _ in series)


def _overview(sensors):
    """Return the Overview tab: speed and overall levels, the latest spectra, the alarm log."""
    overall = {f'/overall/{name}/velocity_rms_mm_s': rr.SeriesLines(colors=[rgb])
               for name, _, rgb in sensors}
    # BarChart.from_fields(color=...) fails in rerun-sdk 0.41 (its values converter): the
    # visualizer is built from the colour component alone.
    spectra = {f'/spectrum/{name}': Visualizer('BarChart', overrides=[
        rr.components.ColorBatch(rgb).described(rr.BarChart.descriptor_color())])
        for name, _, rgb in sensors}
    return rrb.Vertical(
        rrb.Horizontal(
            rrb.TimeSeriesView(origin='speed', name='Speed (rpm)', plot_legend=HIDDEN),
            rrb.TimeSeriesView(origin='overall', plot_legend=HIDDEN, overrides=overall,
                               name=titled('Overall velocity RMS (mm/s)', sensors)),
            column_shares=[1, 1]),
        rrb.BarChartView(origin='spectrum', plot_legend=HIDDEN, overrides=spectra,
                         name=titled('Latest spectrum (m/s^2 peak vs Hz)', sensors)),
        rrb.TextLogView(origin='alarms', name='Alarm log'),
        row_shares=[2, 2, 1], name='Overview')


def _orders(channels, orders):
    """Return the Orders tab: a panel per sensor, its order amplitudes against time."""
    if not channels:
        return rrb.Vertical(rrb.TimeSeriesView(origin='orders', plot_legend=HIDDEN,
                                               name='Order amplitudes (mm/s peak)'),
                            name='Orders')
    panels = [rrb.TimeSeriesView(origin=f'orders/{channel}', plot_legend=HIDDEN,
                                 name=titled(f'{channel}: order amplitudes (mm/s peak)', orders),
                                 overrides={f'/orders/{channel}/{order}':
                                            rr.SeriesLines(colors=[rgb])
                                            for order, _, rgb in orders})
              for channel in channels]
    return rrb.Grid(*panels, grid_columns=2 if len(panels) > 1 else 1, name='Orders')


def _campbell(channels, orders):
    """Return the Campbell tab: the diagram with 3/5 of the width, the order tracks beside."""
    # 2-D plots accumulate points over the whole run (up to the time cursor).
    history = rrb.VisibleTimeRange('stamp', start=rrb.TimeRangeBoundary.infinite(),
                                   end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0))
    # Only the latest operating point (one per order), not a trail of labelled dots.
    now = rrb.VisibleTimeRanges([rrb.VisibleTimeRange(
        'stamp', start=rrb.TimeRangeBoundary.cursor_relative(seconds=-0.5),
        end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0))])
    tracks = {f'/order_tracks/{channel}/{order}': rr.Points2D.from_fields(colors=[rgb])
              for channel in channels for order, _, rgb in orders}
    # The origin is the root, not the plot's entity: a view does not apply its origin's own
    # transform, and that transform (rerun_view._plot_root) is what turns y up and makes
    # rpm against Hz square instead of a strip 6000 wide and 100 high.
    return rrb.Horizontal(
        rrb.Spatial2DView(origin='/', contents='+ /campbell/**', name='Campbell (x rpm, y Hz)',
                          time_ranges=history,
                          overrides={'/campbell/operating_point': [rr.Points2D.from_fields(),
                                                                   now]}),
        rrb.Spatial2DView(origin='/', contents='+ /order_tracks/**', time_ranges=history,
                          overrides=tracks,
                          name=titled('Order tracks (x rpm, y mm/s peak)', orders)),
        column_shares=[3, 2], name='Campbell')


def _waterfall_tab(name: str):
    """Return one sensor's tab: the waterfall against time above the one against speed."""
    mapping = rrb.TensorScalarMapping(colormap='viridis')
    return rrb.Vertical(
        rrb.TensorView(origin=f'waterfall/time/{name}',
                       name=f'{name}: waterfall vs time (frame x Hz, dB)',
                       scalar_mapping=mapping, view_fit='Fill'),
        rrb.TensorView(origin=f'waterfall/speed/{name}',
                       name=f'{name}: waterfall vs speed (speed bin x Hz, dB)',
                       scalar_mapping=mapping, view_fit='Fill'),
        name=name)


def _signals(channels):
    """Return the Signals tab: a panel per sensor, its decimated acceleration."""
    if not channels:
        return rrb.Vertical(rrb.TimeSeriesView(origin='signal', plot_legend=HIDDEN,
                                               name='Acceleration (m/s^2)'), name='Signals')
    panels = [rrb.TimeSeriesView(origin=f'signal/{channel}', plot_legend=HIDDEN,
                                 name=f'{channel}: acceleration (m/s^2)')
              for channel in channels]
    return rrb.Grid(*panels, grid_columns=2 if len(panels) > 1 else 1, name='Signals')


def blueprint(channels: tuple = (), orders: tuple = ()) -> rrb.Blueprint:
    """
    Return the dashboard layout for ``channels`` (sensor names) and ``orders`` (tracked orders).

    Five tabs (:data:`TAB_NAMES`), each filling the window, with the time
    panel collapsed to its controls: 'Overview' (speed and overall velocity
    RMS side by side, the latest spectra, the alarm log), 'Orders' (a grid
    of one order-amplitude plot per sensor), 'Campbell' (the Campbell
    diagram, x rpm and y Hz, with three fifths of the width; the order
    tracks against speed beside it), 'Waterfalls' (a tab per sensor: the
    waterfall against time above the one against speed) and 'Signals' (a
    grid of one acceleration plot per sensor). No plot shows a legend; see
    the module docstring.
    """
    sensors = colours(channels)
    tracked = colours([order_name(o) for o in orders])
    waterfalls = rrb.Tabs(*[_waterfall_tab(name) for name in channels], name='Waterfalls') \
        if channels else rrb.Vertical(rrb.TensorView(origin='waterfall', name='Waterfalls'),
                                      name='Waterfalls')
    return rrb.Blueprint(
        rrb.Tabs(_overview(sensors), _orders(channels, tracked), _campbell(channels, tracked),
                 waterfalls, _signals(channels), active_tab=0),
        rrb.TimePanel(timeline='stamp', state='collapsed'),
        collapse_panels=True,
    )
