"""
The Rerun dashboard layout (blueprint): panels with room at 1920x1080, legends placed.

The structure is checked on the blueprint objects (panel kinds, tabs, shares,
legend corners) because a headless screenshot of the web viewer depends on
how fast a software rasteriser streams the recording (machine load);
docs/report-and-dashboard.md gives the commands that take one.
"""
import numpy as np
import rerun.blueprint as rrb
from rerun.chunk import RrdReader
from rotor_monitor.records import VibrationBlock
from rotor_monitor.views.rerun_view import blueprint, RerunSinks, RerunView

CHANNELS = ('pb_y', 'pb_z', 'block_y', 'block_z')
# At 1920 px wide less the blueprint and selection panels (~500 px), three panels side by side
# would be ~470 px each, too narrow for axis labels and legends: two at most.
MAX_SIDE_BY_SIDE = 2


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
    """Tabs Overview/Campbell/Waterfalls/Signals; Campbell 3:2; a waterfall tab per sensor."""
    root = blueprint(CHANNELS).root_container
    assert root.kind.name.lower() == 'tabs'
    assert [c.name for c in root.contents] == ['Overview', 'Campbell', 'Waterfalls', 'Signals']
    overview, campbell, waterfalls, signals = root.contents
    assert [type(v).__name__ for v in campbell.contents] == ['Spatial2DView', 'Spatial2DView']
    assert [str(v.origin) for v in campbell.contents] == ['campbell', 'order_tracks']
    shares = list(campbell.column_shares)
    assert shares[0] > shares[1], 'the Campbell diagram gets the larger part of the width'
    assert waterfalls.kind.name.lower() == 'tabs'
    assert [t.name for t in waterfalls.contents] == list(CHANNELS)
    for name, tab in zip(CHANNELS, waterfalls.contents):
        assert [str(v.origin) for v in views(tab)] == [f'waterfall/time/{name}',
                                                       f'waterfall/speed/{name}']
        assert all(type(v).__name__ == 'TensorView' for v in views(tab))
    assert any(type(v).__name__ == 'TextLogView' for v in views(overview))
    assert [type(v).__name__ for v in views(signals)] == ['TimeSeriesView']


def test_no_row_squeezes_more_than_two_panels_and_legends_are_placed():
    """No horizontal row of more than two views; plot legends top-left or hidden."""
    root = blueprint(CHANNELS).root_container
    for box in containers(root):
        if box.kind.name.lower() == 'horizontal':
            assert len(box.contents) <= MAX_SIDE_BY_SIDE, [v.name for v in views(box)]
    for view in views(root):
        if type(view).__name__ in ('TimeSeriesView', 'BarChartView'):
            corner, visible = legend(view)
            assert visible is False or corner == rrb.Corner2D.LeftTop.value, view.name


def test_dashboard_without_channels_still_has_every_tab():
    """Before the first vibration block (no channel known) the layout is already complete."""
    root = blueprint(()).root_container
    assert [c.name for c in root.contents] == ['Overview', 'Campbell', 'Waterfalls', 'Signals']


def test_the_blueprint_reaches_the_recording(tmp_path):
    """The layout sent with the first vibration block is in the .rrd: its tabs by name."""
    path = str(tmp_path / 'layout.rrd')
    view = RerunView(RerunSinks(save_path=path), recording_id='layout', start=False)
    view.log_now(VibrationBlock(0, 1024.0, CHANNELS, np.zeros((256, 4), np.float32)))
    view.close()
    assert view.logged == 1
    reader = RrdReader(path)
    stores = reader.blueprints()
    assert stores, 'no blueprint in the recording (the layout failed to send?)'
    names = set()
    for chunk in reader.stream(store=stores[0]):
        batch = chunk.to_record_batch()
        if 'ContainerBlueprint:display_name' in batch.schema.names:
            names.update(str(v[0]) for v in
                         batch.column('ContainerBlueprint:display_name').to_pylist() if v)
    assert {'Overview', 'Campbell', 'Waterfalls', 'Signals', *CHANNELS} <= names
