"""
What an engineer sees in report.html: the summary box first, readable plots, reasons and flags.

A 25 s run-up of the example rig's true rig (+5 % stiffness) is replayed and
its report written; the page is rendered in headless Chromium (Debian's
``chromium``) at 1400 px and read back (DOM, console, screenshot); the
figures are checked on the matplotlib Figure objects the report functions
return (colour bars, axes cut to the data, masked bins) before they become PNGs.
"""
from dataclasses import replace
import json
import math
import os
import shutil
import struct
import subprocess

from helpers import records, write_bag
from helpers import REPLAY_CONFIG as CONFIG
from helpers import REPLAY_FS as FS
from helpers import REPLAY_PERTURB as PERTURB
from helpers import REPLAY_SETTINGS as SETTINGS
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np
import pytest
from rotor_monitor.analysis.resonance_pairing import search_tolerance_pct
from rotor_monitor.offline import report
from rotor_monitor.offline.replay import replay, ReplaySettings
from rotor_monitor.offline.report_coverage import run_clock
from rotor_monitor.offline.report_figures import (
    approached_criticals,
    bode_figure,
    speed_alarm_figure,
    steady_phase,
)
from rotor_monitor.offline.report_layout import envelope, inch_margins, MIN_CELLS, report_figure
from rotor_monitor.offline.report_speed_maps import cascade_figure, fill_gaps, order_map_figure
from rotor_monitor.offline.report_summary import margin_band_rpm, plausibility_flags
from rotor_monitor.offline.series import DecimatedSeries
from rotor_monitor.sim.simulator import RigSimulator

CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')
NO_CHROMIUM = ('headless Chromium is not installed: apt-get install -y chromium '
               "(Debian's package) to check the rendered page")


@pytest.fixture(scope='module')
def written(tmp_path_factory):
    """Return (result, doc, report dir) of a replayed 25 s run-up with its report written."""
    simulator = RigSimulator(CONFIG, truth_perturb=PERTURB, sample_rate_hz=FS, seed=5)
    run = simulator.synthesize('runup:500:3300:25s')
    root = tmp_path_factory.mktemp('report_view')
    bag = write_bag(root / 'bag', records(run), 'sqlite3')
    result = replay(bag, CONFIG, ReplaySettings(comparator=SETTINGS.comparator, progress=False))
    doc = report.write_report(result, root / 'report')
    return result, doc, root / 'report'


def chromium(*args, timeout=120):
    """Run headless Chromium; return (stdout, stderr)."""
    done = subprocess.run([CHROMIUM, '--headless', '--no-sandbox', '--disable-gpu',
                           '--hide-scrollbars', '--enable-logging=stderr', '--v=0', *args],
                          capture_output=True, text=True, timeout=timeout, check=False)
    return done.stdout, done.stderr


def png_size(path):
    """Return (width, height) of a PNG file from its IHDR chunk."""
    with open(path, 'rb') as stream:
        head = stream.read(24)
    assert head[:8] == b'\x89PNG\r\n\x1a\n', f'{path} is not a PNG'
    return struct.unpack('>II', head[16:24])


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_page_in_chromium_opens_with_the_summary_and_no_console_error(written, tmp_path):
    """At 1400 px: the summary box comes first with its numbers, no console error, a screenshot."""
    result, doc, outdir = written
    page = f'file://{outdir / "report.html"}'
    dom, log = chromium('--window-size=1400,1000', '--dump-dom', page)
    assert 'CONSOLE' not in log and 'Uncaught' not in log, log[-2000:]
    summary_at = dom.index('<h2>Summary</h2>')
    assert summary_at < dom.index('<img'), 'the summary box must come before every figure'
    head = doc['headline']
    box = dom[summary_at:dom.index('</div>', summary_at)]
    worst = head['worst_vibration']
    assert f'{worst["velocity_rms_mm_s"]:.1f} mm/s RMS' in box and worst['sensor'] in box
    assert run_clock(worst['t_s']) in box
    assert f'{head["model_agreement"]["median_error_pct"]:+.1f} %' in box
    for row in head['criticals']:
        if row['status'] != 'not reached':
            assert row['critical'] in box
    shot = tmp_path / 'report.png'
    chromium('--window-size=1400,2400', f'--screenshot={shot}', page)
    assert png_size(shot) == (1400, 2400) and os.path.getsize(shot) > 50_000


@pytest.mark.slow
def test_summary_numbers_come_from_the_data(written):
    """Worst level, model agreement and the criticals short of margin are the result's own."""
    result, doc, outdir = written
    head = doc['headline']
    t_ns, values = result.overall.rows()
    i, k = np.unravel_index(np.nanargmax(values), values.shape)
    assert head['worst_vibration']['velocity_rms_mm_s'] == pytest.approx(values[i, k])
    assert head['worst_vibration']['sensor'] == result.channels[k]
    assert head['worst_vibration']['t_s'] == pytest.approx((t_ns[i] - t_ns[0]) / 1e9, abs=1.0)
    matched = [c.error_pct for c in result.comparisons if c.status == 'matched']
    assert head['model_agreement']['median_error_pct'] == pytest.approx(np.median(matched))
    # the 5 % stiffer true rig: predictions about 2.4 % low
    assert -4.0 < head['model_agreement']['median_error_pct'] < -1.0
    assert head['criticals'] and all(r['actual_margin_pct'] < r['required_margin_pct']
                                     for r in head['criticals'])
    assert len(head['criticals']) + head['criticals_clear'] == len(result.comparisons)
    saved = json.loads((outdir / 'summary.json').read_text())
    assert saved['headline']['worst_vibration']['sensor'] == head['worst_vibration']['sensor']


@pytest.mark.slow
def test_page_has_human_times_readable_counters_and_explained_zones(written):
    """No raw ns epoch, no JSON dump of the counters, ISO start time, zone D / x2 explained."""
    result, doc, outdir = written
    page = (outdir / 'report.html').read_text()
    assert str(doc['provenance']['start_ns']) not in page
    assert '2026-01-01T00:00:00Z' in page
    assert '"ingest": {' not in page and '<th>kind</th><th>counter</th>' in page
    assert 'counters are zero</summary>' in page
    if any('setpoints x' in s['message'] for s in doc['alarms']['final']):
        assert 'below the raised setpoints' in page
    assert run_clock(125.04) == '2:05.0' and run_clock(None) == '-'


@pytest.mark.slow
def test_every_critical_not_observed_has_a_reason_from_the_data(written):
    """'not reached' names the covered range; 'not observed' says how long the run dwelt there."""
    result, doc, _ = written
    low, high = result.measured_range_rpm
    rows = doc['critical_speed_comparison']
    assert any(r['status'] == 'not reached' for r in rows)
    for row, c in zip(rows, result.comparisons):
        if c.status == 'matched':
            assert row['reason'] == ''
        elif c.status == 'not reached':
            assert row['reason'].startswith('speed never reached')
            assert f'{high:.0f}' in row['reason']
        else:
            reason = row['reason']
            assert reason, f'no reason for the not-observed critical at {c.predicted.rpm:.0f} rpm'
            if 'pairs with another mode' not in reason:
                tol = float(search_tolerance_pct([c.predicted], 10.0)[0])
                dwell = result.time_between(c.predicted.rpm * (1 - tol / 100),
                                            c.predicted.rpm * (1 + tol / 100))
                assert f'{dwell:.1f} s within' in reason


@pytest.mark.slow
def test_implausible_af_pairing_is_flagged_with_the_numbers(written):
    """A pairing of predicted AF 7.2 with measured AF 82.9 is flagged; a plausible one is not."""
    result, _, _ = written
    matched = next(c for c in result.comparisons if c.status == 'matched')
    odd = replace(matched, predicted=replace(matched.predicted, amplification_factor=7.2),
                  measured=replace(matched.measured, amplification_factor=82.9))
    flags = plausibility_flags(odd)
    assert len(flags) == 1 and 'predicted AF 7.2 vs measured AF 82.9' in flags[0]
    fine = replace(odd, measured=replace(matched.measured, amplification_factor=9.0))
    assert plausibility_flags(fine) == []


@pytest.mark.slow
def test_speed_timeline_is_cut_to_the_run_with_only_approached_criticals(written):
    """x: the run's time; y: its speeds; one line per approached critical; range marked."""
    result, _, _ = written
    approached = approached_criticals(result)
    assert 0 < len(approached) < len(result.prediction.critical_speeds)
    for c in approached:
        assert result.time_between(*margin_band_rpm(c.rpm, c.required_margin_pct)) > 0
    ax = speed_alarm_figure(result).axes[0]
    assert ax.get_xlim() == pytest.approx((0.0, result.duration_s))
    low, high = result.measured_range_rpm
    assert ax.get_ylim()[1] <= 1.05 * max([high] + [c.rpm for c in approached])
    labels = [t.get_text() for t in ax.texts]
    assert len(labels) == len(approached)
    assert any(h.get_label().startswith('operating range') for h in ax.patches)
    # the bands shaded are those of the measured criticals short of their margin, no others
    short = [c for c in result.comparisons if c.status == 'matched' and c.margin_ok is False]
    assert len(ax.patches) == 1 + len([c for c in short if c.predicted in approached])


@pytest.mark.slow
def test_image_plots_have_colour_bars_and_mask_speeds_not_run(written):
    """Cascade and order map: a colour bar with a unit per sensor, x cut to the data, masks."""
    result, _, _ = written
    cascade, order_map = cascade_figure(result), order_map_figure(result)
    n = len(result.channels)
    for fig in (cascade, order_map):
        bars = [ax for ax in fig.axes if ax.get_label() == '<colorbar>']
        assert len(bars) == n and all('dB re 1 m/s^2' in ax.get_ylabel() for ax in bars)
        plots = [ax for ax in fig.axes if ax.get_label() != '<colorbar>' and ax.images]
        assert len(plots) == n, 'one panel per sensor'
    low, high = result.measured_range_rpm
    for ax in cascade.axes:
        if ax.get_label() != '<colorbar>' and ax.images:
            assert ax.get_xlim() == pytest.approx((0.97 * low, 1.03 * high))
            mesh = ax.images[0].get_array()[1:-1, 1:-1]  # without the outer edges' cells
            # speeds the run never had are masked, none inside its range
            centres = 0.5 * (result.cascade.edges_rpm[1:] + result.cascade.edges_rpm[:-1])
            masked = np.ma.getmaskarray(mesh).reshape(-1, centres.size)[0]
            inside = (centres > low + 100) & (centres < high - 100)
            assert masked[centres > 1.2 * high].all() and not masked[inside].any()


@pytest.mark.slow
def test_bode_plots_share_one_speed_axis(written):
    """Every order's Bode plot spans the same speeds: the run's."""
    result, _, _ = written
    limits = {bode_figure(result, order).axes[0].get_xlim() for order in result.store.orders}
    assert len(limits) == 1


@pytest.mark.slow
def test_figures_are_matplotlib_figures_outside_pyplot_one_image_each(written):
    """draw_figures returns Figure objects no pyplot manager holds; the page embeds each once."""
    result, _, outdir = written
    figures = report.draw_figures(result)
    assert list(figures) == ['speed', 'campbell', 'cascade',
                             *[f'{o:g}x' for o in result.store.orders], 'polar', 'order_map']
    drawn = [fig for fig in figures.values() if fig is not None]
    assert drawn and all(isinstance(fig, Figure) and fig.canvas.manager is None
                         for fig in drawn)
    page = (outdir / 'report.html').read_text()
    assert page.count('<img alt=') == len(drawn)


def test_fill_gaps_takes_the_nearest_spectrum_and_masks_speeds_not_run():
    """An empty bin the speed passed takes its nearest filled bin; one it never had is masked."""
    values = np.array([[1.0], [0.0], [0.0], [4.0], [0.0], [0.0]])
    occupied = np.array([True, False, False, True, False, False])
    covered = np.array([True, True, True, True, True, False])
    out = fill_gaps(values, occupied, covered)
    assert out[:5, 0].tolist() == [1.0, 1.0, 4.0, 4.0, 4.0] and out.mask[5, 0]


def test_polar_plot_leaves_out_noise_phase():
    """steady_phase keeps a smoothly turning phase and drops random phase (a quiet sensor)."""
    rng = np.random.default_rng(1)
    smooth = np.exp(1j * np.linspace(0.0, math.pi, 50))
    noise = np.exp(1j * rng.uniform(-math.pi, math.pi, 50))
    assert steady_phase(smooth, 30.0)[1:-1].all()
    assert steady_phase(noise, 30.0).mean() < 0.15


def shown_texts(fig):
    """Return the texts a drawn figure shows: tick labels in view, labels, titles, legends."""
    texts = list(fig.texts)
    for legend in fig.legends:
        texts += legend.get_texts()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            texts += axis.get_ticklabels() + axis.get_ticklabels(minor=True)
        texts += [ax.title, ax.xaxis.label, ax.yaxis.label]
        if ax.get_legend() is not None:
            texts += ax.get_legend().get_texts()
        for t in ax.texts:  # annotations clipped to the axes are drawn only inside it
            clipped = t.get_annotation_clip() and t.xycoords == 'data'
            if not clipped or ax.bbox.contains(*ax.transData.transform(t.xy)):
                texts.append(t)
    return [t for t in texts if t.get_visible() and t.get_text()]


@pytest.mark.slow
def test_figures_fit_their_canvas_with_units_on_every_axis(written):
    """
    Laid out to their size (no tight crop): no text sticks out, every axis says its unit.

    Tick labels, axis labels, titles, legends and the critical speeds' labels of
    every report figure lie inside the canvas (the old figures relied on a crop
    to the content: their legends hung off the figure); every speed, frequency,
    displacement, phase and colour axis names its unit (an order has none).
    """
    result, _, _ = written
    figures = {k: f for k, f in report.draw_figures(result).items() if f is not None}
    assert set(figures) >= {'speed', 'campbell', 'cascade', '1x', 'polar', 'order_map'}
    for key, fig in figures.items():
        canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
        canvas.draw()
        renderer = canvas.get_renderer()
        texts = shown_texts(fig)
        assert len(texts) > 10, key
        for t in texts:
            if t.get_wrap():  # wrapped to the figure when drawn
                continue
            box = t.get_window_extent(renderer)
            assert box.x0 >= -1 and box.y0 >= -1 and box.x1 <= fig.bbox.width + 1 \
                and box.y1 <= fig.bbox.height + 1, f'{key}: {t.get_text()!r} outside the figure'
        for ax in fig.axes:
            if ax.name == 'polar':
                assert '(um peak)' in ax.get_title(), key
                continue
            rows = [t.get_text() for t in ax.get_yticklabels()]
            named_rows = rows and not any(r.lstrip('-\u2212').replace('.', '').isdigit()
                                          for r in rows)
            dimensionless = ax.get_ylabel() == 'order'
            assert named_rows or dimensionless or '(' in ax.get_ylabel(), \
                f'{key}: y axis without a unit'
        bottom = [ax for ax in fig.axes if ax.get_label() != '<colorbar>' and ax.name != 'polar'
                  and ax.xaxis.get_ticklabels() and ax.xaxis.get_ticklabels()[0].get_visible()]
        assert all('(' in ax.get_xlabel() for ax in bottom), f'{key}: x axis without a unit'


@pytest.mark.slow
def test_long_speed_series_is_drawn_with_at_most_two_points_per_pixel_column(written):
    """4000 speed samples with a one-sample spike and dip: 2 points per pixel, both kept."""
    result, _, _ = written
    speed = DecimatedSeries(1)
    first = result.coverage.first_ns
    t_ns = first + np.linspace(0.0, result.duration_s * 1e9, speed.t.size).astype(np.int64)
    rpm = np.linspace(500.0, 3300.0, t_ns.size)
    rpm[1234], rpm[2345] = 3900.0, 50.0
    speed.extend(t_ns, rpm[:, None])
    assert speed.size == t_ns.size
    fig = speed_alarm_figure(replace(result, speed=speed))
    ax = fig.axes[0]
    line = next(line for line in ax.lines if line.get_label() == 'reference speed')
    columns = ax.get_position().width * fig.bbox.width
    assert len(line.get_xdata()) <= 2 * columns + 2 < t_ns.size
    assert line.get_ydata().max() == 3900.0 and line.get_ydata().min() == 50.0
    assert np.all(np.diff(line.get_xdata()) > 0)


def test_envelope_keeps_the_extremes_of_every_pixel_column():
    """min/max per column in x order; a series shorter than 2 points per column unchanged."""
    rng = np.random.default_rng(3)
    x = np.sort(rng.uniform(0.0, 10.0, 20_000))
    y = np.cumsum(rng.normal(size=x.size))
    y[777] = 1e3
    ex, ey = envelope(x, y, 300)
    assert ex.size <= 600 and np.all(np.diff(ex) >= 0)
    assert ey.max() == 1e3 and ey.min() == y.min()
    column = np.minimum((ex - x[0]) / (x[-1] - x[0]) * 300, 299).astype(int)
    every = np.minimum((x - x[0]) / (x[-1] - x[0]) * 300, 299).astype(int)
    for k in (0, 17, 150, 299):
        assert ey[column == k].max() == y[every == k].max()
        assert ey[column == k].min() == y[every == k].min()
    short_x, short_y = envelope(x[:600], y[:600], 300)
    assert short_x is not None and np.array_equal(short_y, y[:600])


def test_margins_wider_than_the_figure_leave_the_axes_their_share():
    """A 10 in left margin on a 12 in figure: margins shrink, the axes keep MIN_CELLS."""
    fig = report_figure(12.0, 5.0)
    grid = inch_margins(fig, 2, 1, left=1.0, right=0.5, top=0.4, bottom=0.6, hgap=0.5)
    assert grid['left'] == pytest.approx(1.0 / 12) and grid['right'] == pytest.approx(1 - 0.5 / 12)
    assert grid['hspace'] == pytest.approx(0.5 / ((5.0 - 1.5) / 2))
    wide = inch_margins(fig, 2, 1, left=10.0, right=2.0, top=0.4, bottom=0.6, hgap=0.5)
    assert wide['right'] - wide['left'] == pytest.approx(MIN_CELLS)
    assert wide['left'] == pytest.approx((1 - MIN_CELLS) * 10.0 / 12.0)
    fig.subplots_adjust(**wide)
    fig.subplots(2, 1)
    fig.canvas.draw()
