"""The Campbell plot's order labels sit inside the axes, clear of the legend beside them."""
from helpers import critical
import numpy as np
from rotor_model import plots
from rotor_model.results import CampbellResult, TrackedMode


def test_order_labels_are_inside_the_axes_and_off_the_legend(tmp_path, monkeypatch):
    """Lines leaving through the right edge (2X) and the top (3X): labels in the axes."""
    kept = []
    monkeypatch.setattr(plots, 'save_figure', lambda fig, path, dpi=None: kept.append(fig))
    speeds = np.linspace(0.0, 7800.0, 5)
    modes = [TrackedMode(0, 'lateral', 'forward', np.full(5, 250.0), np.full(5, 0.02))]
    result = CampbellResult(speeds, modes, [0.5, 1.0, 2.0, 3.0], [critical()],
                            (1500.0, 6000.0))
    plots.plot_campbell(result, tmp_path / 'c.png', 'rig')
    fig = kept[0]
    ax = fig.axes[0]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    legend = ax.get_legend().get_window_extent(renderer)
    labels = [t for t in ax.texts if t.get_text().endswith('X')]
    assert [t.get_text() for t in labels] == ['0.5X', '1X', '2X', '3X']
    for text in labels:
        box = text.get_window_extent(renderer)
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1 + 0.5, text.get_text()
        assert not box.overlaps(legend), f'{text.get_text()} is under the legend'
