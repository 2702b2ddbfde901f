"""
The Rerun dashboard layout (blueprint): panels with room at 1400 px, no legend over data.

The structure is checked on the blueprint objects (panel kinds, tabs, shares,
legends, series colours named in titles); test_v1_dashboard_screenshot.py
takes the screenshot of the web viewer in headless Chromium and checks the
picture (slow: it waits for the software rasteriser to stream the recording).
"""
from helpers import S, sample_prediction
import numpy as np
import rerun.blueprint as rrb
from rerun.blueprint.visualizers import Visualizer
from rerun.chunk import RrdReader
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig
from rotor_monitor.analysis.dsp import SpectrumConfig
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.views.layout import SERIES_COLOURS, TAB_NAMES
from rotor_monitor.views.rerun_view import blueprint, RerunSinks, RerunView

CHANNELS = ('pb_y', 'pb_z', 'block_y', 'block_z')
ORDERS = (0.5, 1.0, 1.5, 2.0)
# At 1400 px wide (side panels collapsed), three panels side by side would be ~460 px each,
# too narrow for axis labels and titles: two at most.
MAX_SIDE_BY_SIDE = 2
PLOTS = ('TimeSeriesView', 'BarChartView')


def views(item):
    """Return every view under a container (depth first)."""
    if isinstance(item, rrb.Container):
        return [v for c in item.contents for v in views(c)]
    return [item]


def containers(item):
    """Return every container under (and including) ``item``."""
    if not isinstance(item, rrb.Container):
        return []
    return [item] + [c for child in item.contents for c in containers(child)]


def legend(view):
    """Return (corner, visible) of a view's plot legend, (None, None) when it has none."""
    plot = view.properties.get('PlotLegend')
    if plot is None:
        return None, None
    corner = plot.corner.as_arrow_array().to_pylist()[0] if plot.corner is not None else None
    visible = plot.visible.as_arrow_array().to_pylist()[0] if plot.visible is not None else None
    return corner, visible


def test_dashboard_is_tabs_with_room_for_campbell_and_waterfalls():
    """Tabs Overview/Orders/Campbell/Waterfalls/Signals; Campbell 3:2; a grid or tab per sensor."""
    root = blueprint(CHANNELS, ORDERS).root_container
    assert root.kind.name.lower() == 'tabs'
    assert [c.name for c in root.contents] == list(TAB_NAMES) == [
        'Overview', 'Orders', 'Campbell', 'Waterfalls', 'Signals']
    overview, orders, campbell, waterfalls, signals = root.contents
    assert [type(v).__name__ for v in campbell.contents] == ['Spatial2DView', 'Spatial2DView']
    # Views of the root: a view does not apply its origin's own transform (y up, square).
    assert [(str(v.origin), str(v.contents)) for v in campbell.contents] == [
        ('/', '+ /campbell/**'), ('/', '+ /order_tracks/**')]
    shares = list(campbell.column_shares)
    assert shares[0] > shares[1], 'the Campbell diagram gets the larger part of the width'
    assert waterfalls.kind.name.lower() == 'tabs'
    assert [t.name for t in waterfalls.contents] == list(CHANNELS)
    for name, tab in zip(CHANNELS, waterfalls.contents):
        assert [str(v.origin) for v in views(tab)] == [f'waterfall/time/{name}',
                                                       f'waterfall/speed/{name}']
        assert all(type(v).__name__ == 'TensorView' for v in views(tab))
    assert any(type(v).__name__ == 'TextLogView' for v in views(overview))
    for tab, entity in ((orders, 'orders'), (signals, 'signal')):
        assert tab.kind.name.lower() == 'grid' and tab.grid_columns == 2
        assert [str(v.origin) for v in views(tab)] == [f'{entity}/{c}' for c in CHANNELS]


def test_no_row_squeezes_more_than_two_panels_and_no_plot_shows_a_legend():
    """No horizontal row (or grid row) of more than two views; every plot's legend hidden."""
    root = blueprint(CHANNELS, ORDERS).root_container
    for box in containers(root):
        kind = box.kind.name.lower()
        if kind == 'horizontal':
            assert len(box.contents) <= MAX_SIDE_BY_SIDE, [v.name for v in views(box)]
        if kind == 'grid':
            assert box.grid_columns <= MAX_SIDE_BY_SIDE, box.name
    plots = [v for v in views(root) if type(v).__name__ in PLOTS]
    assert len(plots) == 3 + 2 * len(CHANNELS)
    for view in plots:
        assert legend(view)[1] is False, f'{view.name}: a legend would cover data'


def override_colours(view):
    """Return {entity path: packed RGBA} of the colour overrides of a view."""
    found = {}
    for path, visualizers in (view.visualizer_overrides or {}).items():
        for visualizer in visualizers if isinstance(visualizers, list) else [visualizers]:
            if not isinstance(visualizer, Visualizer):
                visualizer = visualizer.visualizer()
            for batch in visualizer.overrides:
                if 'color' in str(batch.component_descriptor()).lower():
                    found[str(path)] = batch.as_arrow_array().to_pylist()[0]
    return found


def packed(rgb):
    """Return an sRGB triple packed as Rerun's RGBA u32 (alpha 255)."""
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


def test_every_multi_series_plot_names_the_colour_it_gives_each_series():
    """The title says 'pb_y blue, pb_z orange, ...'; the overrides give exactly those colours."""
    root = blueprint(CHANNELS, ORDERS).root_container
    by_name = {v.name: v for v in views(root)}
    expected = {
        'Overall velocity RMS (mm/s)': {f'/overall/{c}/velocity_rms_mm_s': c for c in CHANNELS},
        'Latest spectrum (m/s^2 peak vs Hz)': {f'/spectrum/{c}': c for c in CHANNELS},
        'Order tracks (x rpm, y mm/s peak)': {
            f'/order_tracks/{c}/{o:g}x': f'{o:g}x' for c in CHANNELS for o in ORDERS},
        **{f'{c}: order amplitudes (mm/s peak)': {f'/orders/{c}/{o:g}x': f'{o:g}x'
                                                  for o in ORDERS} for c in CHANNELS},
    }
    for what, series in expected.items():
        names = list(dict.fromkeys(series.values()))
        title = f'{what}: ' + ', '.join(f'{n} {SERIES_COLOURS[i][0]}'
                                        for i, n in enumerate(names))
        assert title in by_name, (title, sorted(by_name))
        colours = override_colours(by_name[title])
        assert colours == {path: packed(SERIES_COLOURS[names.index(name)][1])
                           for path, name in series.items()}, title
    assert len({rgb for _, rgb in SERIES_COLOURS}) == len(SERIES_COLOURS)


def test_dashboard_without_channels_still_has_every_tab():
    """Before the first vibration block (no channel known) the layout is already complete."""
    root = blueprint(()).root_container
    assert [c.name for c in root.contents] == list(TAB_NAMES)
    assert all(views(tab) for tab in root.contents)


def test_time_panel_is_collapsed_to_its_controls():
    """The time panel (streams list and timeline) would take a quarter of the height."""
    assert str(blueprint(CHANNELS, ORDERS).time_panel.state).lower() == 'collapsed'


def display_names(reader, store, column):
    """Return the display names in one blueprint store's ``column`` (container or view)."""
    names = set()
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if column in batch.schema.names:
            names.update(str(v[0]) for v in batch.column(column).to_pylist() if v)
    return names


def test_one_layout_reaches_the_recording_once_the_orders_are_known(tmp_path):
    """
    A 1500 rpm run through the comparator: one blueprint in the .rrd, tabs and order colours.

    One, not one per channel and order change: a viewer given two layouts in a row showed
    either (the first one had no order colours).
    """
    path = str(tmp_path / 'layout.rrd')
    view = RerunView(RerunSinks(save_path=path), recording_id='layout', start=False)
    comp = Comparator(ComparatorConfig(spectrum=SpectrumConfig(nperseg=1024, averages=2)))
    comp.on_prediction(sample_prediction(48.0))
    fs, omega = 5120.0, 1500.0 * 2 * np.pi / 60
    for k in range(10):  # 2 s of 0.2 s blocks
        stamp = int(k * 0.2 * S)
        comp.on_speed(SpeedSample(stamp, ('engine',), np.array([omega])))
        x = np.cos(omega * (k * 0.2 + np.arange(1024) / fs)).astype(np.float32)
        block = VibrationBlock(stamp, fs, CHANNELS, np.repeat(x[:, None], 4, axis=1))
        view.log_now(block)
        view.log_now(comp.on_vibration(block))
    view.close()
    assert view.logged == 20
    reader = RrdReader(path)
    stores = reader.blueprints()
    assert len(stores) == 1, stores
    assert {*TAB_NAMES, *CHANNELS} <= display_names(reader, stores[0],
                                                    'ContainerBlueprint:display_name')
    views = display_names(reader, stores[0], 'ViewBlueprint:display_name')
    assert f'{CHANNELS[0]}: order amplitudes (mm/s peak): 1x blue' in views, views
