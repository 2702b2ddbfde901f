"""
The report figures' Agg canvas: every text measured and rasterised once per process.

matplotlib 3.11's Agg renderer lays a text out with libraqm each time it draws
it and renders it glyph by glyph from Python (a FreeType call and a blit per
glyph), and measures it again for every new figure: about half of a report
figure's CPU time went on its ~50 texts, most of them tick labels repeated
from panel to panel ('0', '1000', '-50'). :class:`ReportCanvas` (the canvas
of :func:`~rotor_monitor.offline.report_layout.report_figure`) draws with
:class:`ReportRenderer`, which keeps, per process, each string's extent and
its bitmap (FreeType's whole-string rendering, as matplotlib drew text up to
3.10) by string, font, size and dpi, and places the bitmap on whole pixels.
Mathtext and TeX go to matplotlib's own code.
"""
import functools
import math

from matplotlib.backend_bases import GraphicsContextBase
from matplotlib.backends.backend_agg import FigureCanvasAgg, get_hinting_flag, RendererAgg
from matplotlib.font_manager import fontManager, FontProperties, get_font
from matplotlib.text import Text
import numpy as np

# Distinct (string, font, dpi) kept per process: a report has a few hundred.
TEXT_CACHE_SIZE = 4096


@functools.lru_cache(maxsize=TEXT_CACHE_SIZE)
def _laid_out(s: str, prop: FontProperties, dpi: float,
              antialiased: bool) -> tuple[np.ndarray, float, float, float, float]:
    """
    Return (bitmap, x offset, width, height, descent) of the plain text ``s``; pixels.

    ``bitmap`` (rows, columns) uint8 coverage of the string drawn by FreeType
    at ``prop``'s size and ``dpi``, its left edge ``x offset`` right of the
    pen's origin and its bottom ``descent`` below the baseline; width, height
    and descent are those of ``RendererAgg.get_text_width_height_descent``.
    ``prop`` must be a copy: a FontProperties hashes by its mutable state.
    """
    font = get_font(fontManager._find_fonts_by_props(prop))
    font.clear()
    font.set_size(prop.get_size_in_points(), dpi)
    font.set_text(s, 0.0, flags=get_hinting_flag())
    width, height = font.get_width_height()
    descent = font.get_descent() / 64.0
    font.draw_glyphs_to_bitmap(antialiased=antialiased)
    x_offset = font.get_bitmap_offset()[0] / 64.0
    return font.get_image().copy(), x_offset, width / 64.0, height / 64.0, descent


@functools.lru_cache(maxsize=TEXT_CACHE_SIZE)
def _font_height(prop: FontProperties,
                 dpi: float) -> tuple[float, float, float] | tuple[None, None, None]:
    """
    Return (ascent, descent, line gap) in pixels of ``prop``'s font; None each if unknown.

    What ``Text`` reads from the font's OS/2 table (else its hhea table) for
    every layout of every text when the renderer does not say; ``prop`` a copy.
    """
    font = get_font(fontManager._find_fonts_by_props(prop))
    head, os2, hhea = (font.get_sfnt_table('head'), font.get_sfnt_table('OS/2'),
                       font.get_sfnt_table('hhea'))
    if head is None or (os2 is None and hhea is None):
        return None, None, None
    if os2 is not None:
        ascent, descent, gap = os2['sTypoAscender'], os2['sTypoDescender'], os2['sTypoLineGap']
    elif hhea is not None:
        ascent, descent, gap = hhea['ascent'], hhea['descent'], hhea['lineGap']
    # in Text's order of operations: the same floats to the last bit
    scale = 1 / head['unitsPerEm'] * prop.get_size_in_points() * dpi / 72
    return ascent * scale, -descent * scale, gap * scale


class ReportRenderer(RendererAgg):
    """An Agg renderer that measures and rasterises each distinct plain text once per process."""

    def get_text_width_height_descent(self, s: str, prop: FontProperties,
                                      ismath: bool | str) -> tuple[float, float, float]:
        """Return the width, height and descent (pixels) of ``s``; plain text from the cache."""
        if ismath:
            return super().get_text_width_height_descent(s, prop, ismath)
        _, _, width, height, descent = _laid_out(s, prop.copy(), self.dpi, True)
        return width, height, descent

    def _get_font_height_metrics(
            self, prop: FontProperties) -> tuple[float, float, float] | tuple[None, None, None]:
        """Return the ascent, descent and line gap (pixels) of ``prop``'s font, from the cache."""
        return _font_height(prop.copy(), self.dpi)

    def draw_text(self, gc: GraphicsContextBase, x: float, y: float, s: str,
                  prop: FontProperties, angle: float, ismath: bool | str = False,
                  mtext: Text | None = None) -> None:
        """
        Draw ``s`` with its baseline's left end at (``x``, ``y``) pixels (y down), ``angle`` deg.

        A plain text (no mathtext, no font features or language) is the cached
        bitmap, put on the nearest whole pixel; anything else matplotlib draws.
        """
        if ismath or (mtext is not None
                      and (mtext.get_fontfeatures() or mtext.get_language())):
            super().draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)
            return
        antialiased = bool(gc.get_antialiased())
        bitmap, x_offset, _, _, descent = _laid_out(s, prop.copy(), self.dpi, antialiased)
        # the bitmap's lower left corner, x_offset along the text and its bottom row (one
        # below the descent) across it, turned with the text (y down)
        cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        self._renderer.draw_text_image(bitmap, round(x + x_offset * cos + (descent + 1) * sin),
                                       round(y - x_offset * sin + (descent + 1) * cos), angle, gc)


class ReportCanvas(FigureCanvasAgg):
    """The Agg canvas of a report figure: it draws with a :class:`ReportRenderer`."""

    # (width, height, dpi) of the renderer made last
    _renderer_key: tuple[int, int, float] | None = None

    def get_renderer(self) -> RendererAgg:
        """Return the figure's renderer (a new one when its size or dpi changed)."""
        width, height = self.get_width_height(physical=True)
        key = width, height, self.figure.dpi
        if self._renderer_key != key:
            self.renderer = ReportRenderer(width, height, self.figure.dpi)
            self._renderer_key = key
        return self.renderer
