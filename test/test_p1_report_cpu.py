"""
The report figures' cheaper drawing draws what matplotlib draws (issue 15, section 4).

* texts: a report figure rasterises each distinct plain text once per process
  (``report_canvas``), never through matplotlib 3.11's glyph-by-glyph path,
  and puts the ink where matplotlib's own Agg canvas does (within a pixel,
  straight and turned);
* images: ``cell_image`` draws the cells ``pcolormesh(shading='nearest')``
  draws - same colour in every cell, same limits, masked cells grey - as an
  image of the axes' pixels;
* PNG: ``rgb_png`` (rows unfiltered) decodes to the canvas' pixels.
"""
import io
import warnings

from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.text import Text
import numpy as np
from PIL import Image
import pytest
from rotor_monitor.offline import report_canvas
from rotor_monitor.offline.report_figures import rgb_png
from rotor_monitor.offline.report_layout import DPI, report_figure
from rotor_monitor.offline.report_speed_maps import _image_cmap, cell_image, NO_DATA_COLOUR
from scipy.ndimage import binary_dilation


def _texts(fig: Figure) -> None:
    """Draw a few texts of every kind the report has: ticks, turned label, title, legend."""
    ax = fig.add_axes((0.15, 0.15, 0.6, 0.7))
    ax.plot([0, 1000, 2000], [0.5, 2.0, -1.0], label='pb_y run-up')
    ax.set_xlim(0, 2000)
    ax.set_xlabel('reference speed (rpm)')
    ax.set_ylabel('displacement (um peak)')
    ax.set_title('Bode plot of order 1x', fontsize=9)
    ax.annotate('1297 1x m2', (1.0, 0.5), xycoords='axes fraction', fontsize=7, color='C2')
    ax.legend(loc='upper left', bbox_to_anchor=(1.0, 1.0), fontsize=8)


def _ink(fig: Figure) -> np.ndarray:
    """Return a mask (rows, columns) of the figure's dark pixels (text and lines)."""
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    return rgba[:, :, :3].min(axis=2) < 128


def test_report_texts_skip_the_glyph_path_and_land_where_matplotlib_puts_them(monkeypatch):
    """Each plain text is one cached bitmap; its ink is within a pixel of matplotlib's."""
    glyph_draws = []
    original = RendererAgg._draw_text_glyphs_and_boxes

    def counted(self, *args, **kwargs):
        glyph_draws.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(RendererAgg, '_draw_text_glyphs_and_boxes', counted)
    ours = report_figure(6.0, 4.0)
    _texts(ours)
    ours_ink = _ink(ours)
    assert isinstance(ours.canvas.get_renderer(), report_canvas.ReportRenderer)
    assert not glyph_draws, 'a report text went through the per-glyph path'
    theirs = Figure(figsize=(6.0, 4.0), dpi=DPI)
    FigureCanvasAgg(theirs)
    _texts(theirs)
    theirs_ink = _ink(theirs)
    assert glyph_draws, 'the reference is drawn by matplotlib itself'
    # measured alike (extents and font heights from the cache): laid out to the same float
    for mine, reference in zip(ours.findobj(Text), theirs.findobj(Text)):
        assert mine.get_text() == reference.get_text()
        if mine.get_text() and mine.get_visible():
            assert mine.get_window_extent().bounds == reference.get_window_extent().bounds
    near = np.ones((3, 3), bool)  # one pixel around
    assert ours_ink.sum() == pytest.approx(theirs_ink.sum(), rel=0.05)
    assert not (ours_ink & ~binary_dilation(theirs_ink, near)).any()
    assert not (theirs_ink & ~binary_dilation(ours_ink, near)).any()


def test_a_string_is_laid_out_once_per_process_whatever_the_figure():
    """A second figure with the same texts costs FreeType nothing (the tick labels repeat)."""
    first = report_figure(6.0, 4.0)
    _texts(first)
    first.canvas.draw()
    before = report_canvas._laid_out.cache_info()
    second = report_figure(6.0, 4.0)
    _texts(second)
    second.canvas.draw()
    after = report_canvas._laid_out.cache_info()
    assert after.misses == before.misses and after.hits > before.hits
    assert np.array_equal(np.asarray(first.canvas.buffer_rgba()),
                          np.asarray(second.canvas.buffer_rgba()))


def _pixel(fig: Figure, ax, x: float, y: float) -> np.ndarray:
    """Return the RGB (0-1) of the pixel at data (x, y) of ``ax``."""
    px, py = ax.transData.transform((x, y))
    rgba = np.asarray(fig.canvas.buffer_rgba())
    return rgba[int(fig.bbox.height - py), int(px), :3] / 255.0


def test_cell_image_draws_the_cells_of_pcolormesh_nearest():
    """Every cell in its colour between its neighbours' midpoints; limits and mask alike."""
    x = np.array([600.0, 700.0, 900.0, 1300.0, 2100.0])  # steps growing like the order map's
    y = np.array([0.0, 0.5, 1.0, 1.5])
    values = np.ma.masked_array(np.arange(20.0).reshape(4, 5), mask=np.zeros((4, 5), bool))
    values[2, 3] = np.ma.masked
    cmap = _image_cmap('magma')
    fig = report_figure(8.0, 4.0)
    mesh_ax = fig.add_axes((0.05, 0.1, 0.4, 0.8))
    image_ax = fig.add_axes((0.55, 0.1, 0.4, 0.8))
    mesh_ax.pcolormesh(x, y, values, shading='nearest', cmap=cmap, vmin=0.0, vmax=19.0)
    image = cell_image(image_ax, x, y, values, cmap=cmap, vmin=0.0, vmax=19.0)
    assert image_ax.get_xlim() == pytest.approx(mesh_ax.get_xlim())
    assert image_ax.get_ylim() == pytest.approx(mesh_ax.get_ylim())
    assert image_ax.get_xlim() == pytest.approx((550.0, 2500.0))
    fig.canvas.draw()
    x_edges = np.r_[550.0, 0.5 * (x[1:] + x[:-1]), 2500.0]
    y_edges = np.r_[-0.25, 0.5 * (y[1:] + y[:-1]), 1.75]
    for i in range(y.size):
        for j in range(x.size):
            # inside the cell, a few pixels from its edges (a cell is 9+ pixels wide)
            for fx in (0.2, 0.5, 0.8):
                px = x_edges[j] + fx * (x_edges[j + 1] - x_edges[j])
                py = 0.5 * (y_edges[i] + y_edges[i + 1])
                seen = _pixel(fig, image_ax, px, py)
                assert seen == pytest.approx(_pixel(fig, mesh_ax, px, py), abs=1.5 / 255)
                expected = to_rgb(NO_DATA_COLOUR) if (i, j) == (2, 3) \
                    else cmap(values[i, j] / 19.0)[:3]
                assert seen == pytest.approx(expected, abs=1.5 / 255)
    assert image.get_cmap() is cmap and image.norm.vmin == 0.0 and image.norm.vmax == 19.0


def test_cell_image_of_cells_without_data_draws_them_grey_without_a_warning():
    """Masked cells holding anything (an empty bin's uninitialised memory), a NaN cell: no data."""
    values = np.ma.masked_array(np.arange(6.0).reshape(2, 3), mask=[[1, 0, 0], [0, 0, 1]])
    values.data[0, 0], values.data[1, 2], values.data[1, 0] = 1e308, -np.inf, np.nan
    fig = report_figure(4.0, 3.0)
    ax = fig.add_axes((0.1, 0.1, 0.8, 0.8))
    cmap = _image_cmap('magma')
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        cell_image(ax, np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0]), values, cmap=cmap,
                   vmin=0.0, vmax=5.0)
        fig.canvas.draw()
    grey = to_rgb(NO_DATA_COLOUR)
    for (i, j), expected in {(0, 0): grey, (1, 2): grey, (1, 0): grey,
                             (0, 1): cmap(1.0 / 5.0)[:3], (1, 1): cmap(4.0 / 5.0)[:3]}.items():
        assert _pixel(fig, ax, 1.0 + j, float(i)) == pytest.approx(expected, abs=1.5 / 255)


def test_rgb_png_decodes_to_the_canvas_pixels():
    """The report's PNG is the drawn canvas, RGB, pixel for pixel."""
    fig = report_figure(3.0, 2.0)
    _texts(fig)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    decoded = Image.open(io.BytesIO(rgb_png(rgba)))
    assert decoded.mode == 'RGB' and decoded.size == (rgba.shape[1], rgba.shape[0])
    assert np.array_equal(np.asarray(decoded), rgba[:, :, :3])
