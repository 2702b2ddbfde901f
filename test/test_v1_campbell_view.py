"""The dashboard's Campbell plot: cut at 1.1x the highest mode, square, y up (read back)."""
from helpers import read_rrd, rows, sample_prediction
import numpy as np
from rotor_monitor.views.rerun_view import CAMPBELL_HEADROOM, RerunSinks, RerunView


def test_order_lines_end_at_the_top_of_the_modes_and_the_plot_is_square(tmp_path):
    """A flat 48 Hz mode to 6000 rpm: the 1x line ends at (3168 rpm, 52.8 Hz), y scaled up."""
    path = str(tmp_path / 'campbell.rrd')
    view = RerunView(RerunSinks(save_path=path), start=False)
    view.log_now(sample_prediction(48.0))  # orders [1.0], speeds 0-6000 rpm
    view.close()
    got = read_rrd(path)
    top = CAMPBELL_HEADROOM * 48.0
    line = np.array(rows(got['/campbell/orders/1x'], 'LineStrips2D:strips')[-1][0])
    # Before: the 1x line ran to (6000 rpm, 100 Hz), twice the mode's height.
    np.testing.assert_allclose(line, [[0.0, 0.0], [top * 60.0, top]], rtol=1e-6)
    bounds = np.array(rows(got['/campbell/operating_range'], 'LineStrips2D:strips')[-1])
    np.testing.assert_allclose(np.max(bounds[..., 1]), top, rtol=1e-6)  # float32
    scale = rows(got['/campbell'], 'Transform3D:scale')[-1][0]
    # x 0-6000 rpm and y 0-52.8 Hz drawn square, y up (negative: image y points down).
    np.testing.assert_allclose(scale, [1.0, -6000.0 / top, 1.0], rtol=1e-6)
