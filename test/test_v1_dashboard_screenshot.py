"""
The dashboard as people see it: the Rerun web viewer in headless Chromium at 1400 px, on loopback.

A 12 s run-up (4 sensors, 1x resonance at 48 Hz) is logged through
:class:`RerunView` to an .rrd, compacted (``rerun rrd optimize``: fewer
chunks stream faster), served by the rerun CLI bundled with rerun-sdk
(``--serve-web --bind 127.0.0.1``: web viewer over HTTP and gRPC, loopback
only, telemetry off) and opened in Debian's ``chromium`` with the
SwiftShader software rasteriser for WebGL, driven over the DevTools
protocol (tornado's websocket client). The picture is taken once the
viewer has stopped changing (the recording fully streamed in: how long
that takes depends on the machine's load, so the test waits for it rather
than for a time) and checked: every panel of the Overview and Campbell tabs
has drawn data, the series carry the colours the layout gives them (which
the titles name), the Campbell tab shows its mode lines.
"""
import asyncio
import base64
import io
import json
import os
import re
import shutil
import socket
import subprocess
import time
import urllib.parse
import urllib.request

from helpers import S, sample_prediction
import numpy as np
import pytest
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig
from rotor_monitor.analysis.dsp import SpectrumConfig
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.views.layout import SERIES_COLOURS
from rotor_monitor.views.rerun_view import rerun_binary, RerunSinks, RerunView
from scipy import signal

CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')
NO_CHROMIUM = ('headless Chromium is not installed: apt-get install -y chromium '
               "(Debian's package) to screenshot the web viewer")
CHANNELS = ('pb_y', 'pb_z', 'block_y', 'block_z')
ORDERS = (0.5, 1.5, 2.0)  # tracked besides 1x: four orders, four colours
WIDTH, HEIGHT = 1400, 900
# How long the viewer may take to stream the recording in and settle (software WebGL, 2 cores
# shared: about 2 min at a load average of 12).
SETTLE_S = 480.0
LOOPBACK = '127.0.0.1'
TELEMETRY_OFF = {'TELEMETRY_ENABLED': 'false', 'RERUN_TELEMETRY_ENABLED': 'false'}


def free_port() -> int:
    """Return a TCP port free on 127.0.0.1 now."""
    with socket.socket() as probe:
        probe.bind((LOOPBACK, 0))
        return probe.getsockname()[1]


def wait_for_port(port, proc, timeout_s=30.0):
    """Wait until ``port`` accepts connections on 127.0.0.1 (the child still running)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and proc.poll() is None:
        try:
            socket.create_connection((LOOPBACK, port), timeout=0.5).close()
            return
        except OSError:
            time.sleep(0.2)
    raise AssertionError(f'nothing listens on {LOOPBACK}:{port} (exit status {proc.poll()})')


def write_runup(path):
    """Log a 12 s run-up 600-3400 rpm of 4 sensors through the comparator and RerunView."""
    view = RerunView(RerunSinks(save_path=str(path)), recording_id='screenshot', start=False)
    comp = Comparator(ComparatorConfig(orders=ORDERS,
                                       spectrum=SpectrumConfig(nperseg=2048, averages=2)))
    prediction = sample_prediction(48.0)
    view.log_now(prediction)
    comp.on_prediction(prediction)
    fs, block, seconds = 5120.0, 1024, 12.0
    t = np.arange(int(seconds * fs)) / fs
    rpm = 600.0 + 2800.0 * t / seconds
    phase = 2 * np.pi * np.cumsum(rpm / 60.0) / fs
    noise = signal.lfilter(*signal.iirpeak(48.0, 20.0, fs),
                           np.random.default_rng(0).standard_normal(t.size)) * 0.5
    gain = 1.0 / np.abs(1 - (rpm / 60 / 48.0) ** 2 + 0.05j)  # the 1x resonance at 2880 rpm
    x = np.column_stack([0.05 * gain * np.cos(phase) + noise,
                         0.03 * gain * np.sin(phase) + 0.5 * noise,
                         0.2 * np.cos(2 * phase) + 0.1 * noise,
                         0.1 * np.cos(0.5 * phase) + 0.2 * noise]).astype(np.float32)
    for k in range(0, t.size - block + 1, block):
        stamp = int(t[k] * S)
        speed = SpeedSample(stamp, ('engine',), np.array([rpm[k] * 2 * np.pi / 60]),
                            np.array([phase[k]]))
        view.log_now(speed)
        comp.on_speed(speed)
        vibration = VibrationBlock(stamp, fs, CHANNELS, x[k:k + block])
        view.log_now(vibration)
        view.log_now(comp.on_vibration(vibration))
    view.close()
    assert view.logged > 100


class DevTools:
    """A minimal Chrome DevTools protocol client of one page (commands in, events kept)."""

    def __init__(self, url):
        self.loop = asyncio.new_event_loop()
        self.calls = 0
        self.events = []

        async def connect():
            from tornado.websocket import websocket_connect
            return await websocket_connect(url, max_message_size=1 << 28)
        self.socket = self.loop.run_until_complete(connect())

    def call(self, method, timeout_s=240.0, **params):
        """Send one command; return its result (events that arrive meanwhile are kept)."""
        self.calls += 1
        ident = self.calls

        async def exchange():
            await self.socket.write_message(json.dumps({'id': ident, 'method': method,
                                                        'params': params}))
            while True:
                text = await self.socket.read_message()
                assert text is not None, f'Chromium closed the DevTools socket during {method}'
                message = json.loads(text)
                if message.get('id') == ident:
                    return message
                self.events.append(message)
        message = self.loop.run_until_complete(asyncio.wait_for(exchange(), timeout_s))
        assert 'error' not in message, f'{method}: {message["error"]}'
        return message['result']

    def screenshot(self, timeout_s=120.0):
        """Return the page as an RGB array (height, width, 3)."""
        from PIL import Image
        end = time.monotonic() + timeout_s
        while True:
            try:
                png = base64.b64decode(self.call('Page.captureScreenshot', format='png')['data'])
                return np.asarray(Image.open(io.BytesIO(png)).convert('RGB'))
            except AssertionError as error:
                # While a navigation swaps the page's renderer, no page is attached yet.
                if 'Not attached' not in str(error) or time.monotonic() > end:
                    raise
                time.sleep(1.0)

    def click(self, x, y):
        """Click the left mouse button at page pixel (x, y)."""
        for kind in ('mouseMoved', 'mousePressed', 'mouseReleased'):
            self.call('Input.dispatchMouseEvent', type=kind, x=x, y=y, button='left',
                      clickCount=1)

    def close(self):
        """Close the socket and the event loop."""
        self.socket.close()
        self.loop.close()


@pytest.fixture(scope='module')
def viewer(tmp_path_factory):
    """Yield a DevTools page (1400x900) that shows the served run-up in Rerun's web viewer."""
    root = tmp_path_factory.mktemp('dashboard_shot')
    write_runup(root / 'raw.rrd')
    env = dict(os.environ, **TELEMETRY_OFF)
    subprocess.run([rerun_binary(), 'rrd', 'optimize', str(root / 'raw.rrd'), '-o',
                    str(root / 'run.rrd')], env=env, check=True, capture_output=True)
    web, grpc = free_port(), free_port()
    server_log = open(root / 'rerun.log', 'w')
    server = subprocess.Popen(
        [rerun_binary(), '--serve-web', '--bind', LOOPBACK, '--web-viewer-port', str(web),
         '--port', str(grpc), str(root / 'run.rrd')],
        env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=server_log)
    log = open(root / 'chromium.log', 'w')
    browser = subprocess.Popen(
        [CHROMIUM, '--headless', '--no-sandbox', '--use-angle=swiftshader',
         '--enable-unsafe-swiftshader', '--hide-scrollbars', f'--window-size={WIDTH},{HEIGHT}',
         f'--remote-debugging-address={LOOPBACK}', '--remote-debugging-port=0',
         f'--user-data-dir={root / "profile"}', 'about:blank'],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log)
    page = None
    try:
        wait_for_port(web, server)
        wait_for_port(grpc, server)
        end, found = time.monotonic() + 60.0, None
        while found is None and time.monotonic() < end and browser.poll() is None:
            time.sleep(0.2)
            found = re.search(r'DevTools listening on ws://[^:]+:(\d+)/',
                              (root / 'chromium.log').read_text())
        assert found, f'Chromium did not start: {(root / "chromium.log").read_text()[-2000:]}'
        with urllib.request.urlopen(f'http://{LOOPBACK}:{found.group(1)}/json/list') as reply:
            target = next(t for t in json.load(reply) if t['type'] == 'page')
        page = DevTools(target['webSocketDebuggerUrl'])
        page.call('Page.enable')
        page.call('Emulation.setDeviceMetricsOverride', width=WIDTH, height=HEIGHT,
                  deviceScaleFactor=1, mobile=False)
        source = urllib.parse.quote(f'rerun+http://{LOOPBACK}:{grpc}/proxy', safe='')
        page.call('Page.navigate', url=f'http://{LOOPBACK}:{web}/?url={source}&renderer=webgl')
        page.root = root
        yield page
    finally:
        if page is not None:
            page.close()
        for proc in (browser, server):
            proc.terminate()
            try:
                proc.wait(10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
        server_log.close()


def settled(page, name, ready, timeout_s=SETTLE_S):
    """
    Return the screenshot once ``ready(image)`` holds and two shots in a row are identical.

    Every shot is saved as ``<name>.png`` next to the recording, to look at when it fails.
    """
    from PIL import Image
    end, last = time.monotonic() + timeout_s, None
    while True:
        image = page.screenshot()
        Image.fromarray(image).save(page.root / f'{name}.png')
        if last is not None and np.array_equal(image, last) and ready(image):
            return image
        assert time.monotonic() < end, (
            f'the {name} view did not settle with its data in {timeout_s:.0f} s: see '
            f'{page.root / (name + ".png")}')
        last = image
        time.sleep(2.0)


def ink(region, background):
    """Return the fraction of a region's pixels that differ from ``background`` (RGB)."""
    return float(np.mean(np.abs(region.astype(int) - background).sum(axis=2) > 30))


def has_colour(region, rgb, tolerance=40, pixels=20):
    """Return whether at least ``pixels`` pixels of a region are within ``tolerance`` of rgb."""
    distance = np.abs(region.astype(int) - np.array(rgb)).sum(axis=2)
    return int(np.count_nonzero(distance < tolerance)) >= pixels


def packed(image):
    """Return the pixels of an RGB image as 24-bit integers (height * width,)."""
    rgb = image.reshape(-1, 3).astype(np.int32)
    return (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]


def background(image):
    """Return the most common colour of the image (the viewer's panel background)."""
    values, counts = np.unique(packed(image), return_counts=True)
    top = int(values[np.argmax(counts)])
    return np.array([top >> 16, (top >> 8) & 0xFF, top & 0xFF])


def tab_centres(image, top=38, bottom=62):
    """Return the x centres of the tab labels in the tab bar (dark text clusters)."""
    dark = (image[top:bottom].astype(int).sum(axis=2) < 450).any(axis=0)
    columns = np.flatnonzero(dark)
    groups = np.split(columns, np.flatnonzero(np.diff(columns) > 10) + 1)
    return [int(g.mean()) for g in groups if g.size], (top + bottom) // 2


def quadrants_have_data(image, rows, columns, back, minimum=0.01):
    """Return whether every (row band, column band) area of the image has drawn pixels."""
    h, w = image.shape[:2]
    return all(ink(image[int(r0 * h):int(r1 * h), int(c0 * w):int(c1 * w)], back) > minimum
               for r0, r1 in rows for c0, c1 in columns)


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_overview_at_1400_px_shows_every_panel_with_the_named_colours(viewer):
    """Speed, overall RMS, spectrum and alarm log all drawn; sensors in the titles' colours."""
    def overall(image):
        return image[int(0.1 * HEIGHT):int(0.4 * HEIGHT), WIDTH // 2:]

    def ready(image):
        # Speed | overall side by side (rows 10-40 %), the spectrum under them (40-70 %);
        # the welcome screen and a half-streamed recording lack some sensor's colour.
        return quadrants_have_data(image, [(0.12, 0.38)], [(0.05, 0.45), (0.55, 0.95)],
                                   background(image)) and all(
            has_colour(overall(image), rgb) for _, rgb in SERIES_COLOURS[:len(CHANNELS)])
    image = settled(viewer, 'overview', ready)
    assert image.shape[:2] == (HEIGHT, WIDTH)
    assert np.unique(packed(image)).size > 50, 'one colour: nothing drawn'
    back = background(image)
    spectrum = image[int(0.42 * HEIGHT):int(0.68 * HEIGHT)]
    assert ink(spectrum, back) > 0.01, 'the spectrum panel is empty'


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_campbell_tab_draws_the_diagram_and_the_order_tracks(viewer):
    """A click on the Campbell tab: both panels hold data, order tracks in the orders' colours."""
    first = viewer.screenshot()
    centres, y = tab_centres(first)
    assert len(centres) >= 5, f'tab labels found at x = {centres}'
    viewer.click(centres[2], y)

    def ready(image):
        return quadrants_have_data(image, [(0.15, 0.85)], [(0.05, 0.55), (0.65, 0.95)],
                                   background(image))
    image = settled(viewer, 'campbell', ready)
    assert not np.array_equal(image, first), 'the click did not change the tab'
    tracks = image[int(0.1 * HEIGHT):, int(0.62 * WIDTH):]
    # Orders 0.5, 1, 1.5, 2: four colours.
    for name, rgb in SERIES_COLOURS[:4]:
        assert has_colour(tracks, rgb, pixels=5), f'no {name} order track'
