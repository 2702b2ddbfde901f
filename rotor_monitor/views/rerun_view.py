"""
Test-cell dashboard in Rerun, fed from a queue so ROS callbacks never wait.

:class:`RerunView` takes records (SpeedSample, VibrationBlock or its
DecimatedSignal, Prediction, ComparatorOutput, AlarmEvent) through
:meth:`RerunView.submit`, which only appends to a bounded queue (the oldest
item is dropped and counted when full); a worker thread logs them. Offline
(the replay) :meth:`RerunView.log_now` logs in the caller's thread instead:
no queue, no drops, no back-pressure. Sinks (any combination): spawn a
viewer, serve gRPC on 127.0.0.1 for a web viewer, save an .rrd file.

Entities (timeline ``stamp`` = message time):

* ``speed/rpm`` reference speed; ``signal/<ch>`` decimated acceleration;
* ``spectrum/<ch>`` latest amplitude spectrum (BarChart, abscissa Hz);
* ``waterfall/time/<ch>`` spectrogram rows (recent frames x Hz, dB) and
  ``waterfall/speed/<ch>`` (speed bins x Hz, dB, latest spectrum per bin);
* ``overall/<ch>/velocity_rms_mm_s``, ``orders/<ch>/<o>x`` order amplitudes
  (mm/s peak) against time, ``order_tracks/<ch>/<o>x`` the same against
  speed (2-D plot: x rpm, y mm/s, one point per spectrum frame);
* ``campbell/modes/<i>``, ``campbell/orders/<o>x``, ``campbell/critical_speeds``,
  ``campbell/operating_range``, ``campbell/operating_point``,
  ``campbell/measured_peaks`` (2-D plot: x rpm, y Hz);
* ``alarms/log`` the alarm log (TextLog).

The layout (blueprint) that shows them is :mod:`rotor_monitor.views.layout`;
it is sent once the channels and the tracked orders are known (it colours
each series), and again when either changes.

2-D plots (Campbell, order tracks) are in data units under a root whose
transform flips y up and scales it to a square view; their views show every
point logged up to the time cursor, so the worker keeps no growing history.

Offline (``column_rows`` > 0) the time series (speed, overall levels, order
amplitudes and order tracks), the spectra and the waterfall images are
collected per entity and sent ``column_rows`` rows at a time with Rerun's
columnar ``send_columns`` instead of one ``log`` call per row
(:mod:`rotor_monitor.views.rerun_columns`): the calls, not the values, are
what logging costs. Live, spectra and images go out one row per call as they
come, the same way.
"""
from collections import deque
from dataclasses import dataclass
import math
import os
import socket
import subprocess
import threading
import time
from typing import Union

import numpy as np
import rerun as rr
import rerun_cli
from rotor_model.units import RPM_PER_RAD_S
from rotor_monitor.analysis.comparator import ComparatorOutput
from rotor_monitor.records import (
    AlarmEvent,
    ERROR,
    OK,
    Prediction,
    SpeedSample,
    STALE,
    VibrationBlock,
    WARN,
)
from rotor_monitor.views.dashboard_feed import (
    DECIMATE_HZ,
    DecimatedSignal,
    MAX_FREQ_HZ,
    signal_decimation,
)
from rotor_monitor.views.layout import blueprint, order_name
from rotor_monitor.views.rerun_columns import (
    ColumnBuffer,
    image,
    marks,
    POINT,
    SCALAR,
    TEXT,
    time_column,
    TRACK_RADIUS,
)

# What the dashboard logs (:meth:`RerunView.submit`, :meth:`RerunView.log_now`).
DashboardRecord = Union[SpeedSample, VibrationBlock, DecimatedSignal, Prediction,
                        ComparatorOutput, AlarmEvent]

TEXT_LEVEL = {OK: rr.TextLogLevel.INFO, WARN: rr.TextLogLevel.WARN,
              ERROR: rr.TextLogLevel.ERROR, STALE: rr.TextLogLevel.DEBUG}
# Frequency bins of a waterfall image at most (wider spectra: the loudest bin of each group).
WATERFALL_BINS = 512
# The waterfall images: spectrum frames (or speed bins) x frequency bins.
TIME_WATERFALL = image(('frame', 'frequency'))
SPEED_WATERFALL = image(('speed_bin', 'frequency'))
# The Campbell plot's measured points: peaks found in a spectrum, the orders at the speed now.
MEASURED_PEAKS = marks((0, 120, 255), rr.Radius.ui_points(2.0))
OPERATING_POINT = marks((255, 0, 0), rr.Radius.ui_points(5.0))
# Top of the Campbell plot over the highest predicted mode: order lines, measured peaks and
# operating points above it are cut there, or the auto-fitted view would squash the modes.
CAMPBELL_HEADROOM = 1.1


@dataclass(frozen=True)
class RerunSinks:
    """
    Where the dashboard goes.

    ``spawn`` start a local viewer; ``serve_grpc`` serve on 127.0.0.1 at
    ``grpc_port`` (a viewer connects to ``rerun+http://127.0.0.1:<port>/proxy``,
    e.g. through an SSH tunnel); ``save_path`` write an .rrd file ('' = none).
    """

    spawn: bool = False
    serve_grpc: bool = False
    grpc_port: int = 9876
    save_path: str = ''

    @property
    def enabled(self) -> bool:
        """Return True when at least one sink is chosen."""
        return self.spawn or self.serve_grpc or bool(self.save_path)


def rerun_binary() -> str:
    """
    Return the path of the rerun CLI bundled with rerun-sdk (or ``$RERUN_CLI_PATH``).

    The native binary itself, not the python wrapper, so that terminating the
    child process ends the server.
    """
    return os.environ.get('RERUN_CLI_PATH') or os.path.join(
        os.path.dirname(rerun_cli.__file__), 'rerun')


def _stamp(ns):
    """Return integer ns as a numpy datetime64 (ns) for the ``stamp`` timeline."""
    return np.datetime64(int(ns), 'ns')


def _db(values):
    """Return 20 log10 of an amplitude array (floored at -200 dB)."""
    return 20.0 * np.log10(np.maximum(values, 1e-10))


class RerunView:
    """
    Non-blocking Rerun logger for the comparator's records.

    ``queue_size`` items are buffered; ``decimate_hz`` target rate of the
    logged time signals; ``max_freq_hz`` top of the logged spectra;
    ``waterfall_rows`` frames kept in the time waterfall; ``speed_bins``
    (low, high, step) rpm of the speed waterfall rows; ``waterfall_period_s``
    message time between two logs of the waterfall images (every spectrum
    still enters them). Rerun keeps every logged image, so re-logging both
    whole waterfalls with each spectrum would grow a saved .rrd by about
    0.5 MB per channel and segment; they are logged as float16 dB, at most
    WATERFALL_BINS frequency bins wide. ``column_rows`` > 0 (offline) sends
    the time series, spectra and images in columns of that many rows (see
    the module docstring; :meth:`close` sends the rest); 0 logs every row as
    it comes (live).
    """

    def __init__(self, sinks, application_id='rotor_monitor', recording_id=None,
                 queue_size=256, decimate_hz=DECIMATE_HZ, max_freq_hz=MAX_FREQ_HZ,
                 waterfall_rows=200,
                 speed_bins=(0.0, 8000.0, 100.0), start=True, waterfall_period_s=2.0,
                 column_rows=0):
        """Open the sinks and start the worker (unless ``start`` is False)."""
        self.sinks = sinks
        self.decimate_hz = float(decimate_hz)
        self.max_freq_hz = float(max_freq_hz)
        self.waterfall_rows = int(waterfall_rows)
        self.waterfall_period_ns = int(float(waterfall_period_s) * 1e9)
        self._waterfall_logged_ns = {}
        self.speed_edges = np.arange(*speed_bins)
        self.dropped = 0
        self.logged = 0
        self.url = ''
        self._queue = deque(maxlen=int(queue_size))
        self._cond = threading.Condition()
        self._closing = False
        self._channels = ()
        self._orders = ()
        self._campbell_top_hz = math.inf
        self._waterfall = {}
        self._speed_waterfall = {}
        self._tracks_scaled = False
        self.column_rows = int(column_rows)
        self._server = None
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id)
        self._columns = ColumnBuffer(self.rec, self.column_rows)
        targets = [rr.FileSink(sinks.save_path)] if sinks.save_path else []
        if sinks.serve_grpc:
            self.url = self._start_server(int(sinks.grpc_port))
            targets.append(rr.GrpcSink(self.url))
        if sinks.spawn:
            port = int(sinks.grpc_port) + 1 if sinks.serve_grpc else 9876
            self.rec.spawn(port=port, connect=False)
            targets.append(rr.GrpcSink(f'rerun+http://127.0.0.1:{port}/proxy'))
        if targets:
            self.rec.set_sinks(*targets)
        self._worker = threading.Thread(target=self._run, name='rerun_view', daemon=True)
        if start:
            self._worker.start()

    def _start_server(self, port, timeout_s=15.0):
        """
        Start a Rerun gRPC server bound to 127.0.0.1:``port``; return its URL.

        rr.serve_grpc listens on every interface, so the server is the rerun
        CLI in a child process with ``--bind 127.0.0.1`` (ended by close()).
        """
        env = dict(os.environ, TELEMETRY_ENABLED='false', RERUN_TELEMETRY_ENABLED='false')
        self._server = subprocess.Popen(
            [rerun_binary(), '--serve-grpc', '--bind', '127.0.0.1', '--port', str(port)],
            env=env, stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self._server.poll() is not None:
                break
            try:
                socket.create_connection(('127.0.0.1', port), timeout=0.2).close()
                return f'rerun+http://127.0.0.1:{port}/proxy'
            except OSError:
                time.sleep(0.1)
        self._stop_server()
        raise RuntimeError(f'rerun_grpc_port={port}: the Rerun gRPC server did not start '
                           '(port in use?)')

    def _stop_server(self):
        """End the gRPC server child process, if this view started one."""
        if self._server is not None:
            self._server.terminate()
            try:
                self._server.wait(5.0)
            except subprocess.TimeoutExpired:
                self._server.kill()
                self._server.wait()
            self._server = None

    def start(self) -> None:
        """Start the worker thread (when constructed with ``start=False``)."""
        if not self._worker.is_alive():
            self._worker.start()

    def submit(self, record: DashboardRecord) -> bool:
        """Queue a record for logging without blocking; False when an older one was dropped."""
        with self._cond:
            full = len(self._queue) == self._queue.maxlen
            if full:
                self.dropped += 1
            self._queue.append(record)
            self._cond.notify()
        return not full

    def close(self, timeout_s: float = 10.0) -> None:
        """Log what is queued, stop the worker and flush the sinks."""
        with self._cond:
            self._closing = True
            self._cond.notify()
        if self._worker.is_alive():
            self._worker.join(timeout_s)
        self.flush_columns()
        self.rec.flush()
        self.rec.disconnect()
        self._stop_server()

    def _run(self):
        """Worker: take records off the queue and log them until closed."""
        while True:
            with self._cond:
                while not self._queue and not self._closing:
                    self._cond.wait()
                if not self._queue:
                    return
                record = self._queue.popleft()
            self.log_now(record)

    def log_now(self, record: DashboardRecord) -> None:
        """
        Log one record in the calling thread, bypassing the queue (offline replay).

        Nothing is dropped and nothing waits for the worker; use it instead of
        :meth:`submit` on a view made with ``start=False``. A record that cannot
        be logged is reported in the alarm log, never raised.
        """
        try:
            self._log(record)
            self.logged += 1
        except Exception as exc:  # noqa: B902 - the dashboard must never stop the monitor
            self.rec.log('alarms/log', rr.TextLog(f'dashboard: cannot log '
                                                  f'{type(record).__name__}: {exc}',
                                                  level=rr.TextLogLevel.WARN))

    def _log(self, record):
        """Dispatch one record to its logger."""
        if isinstance(record, SpeedSample):
            self._log_speed(record)
        elif isinstance(record, VibrationBlock):
            self._log_signal(record)
        elif isinstance(record, DecimatedSignal):
            self._log_decimated(record)
        elif isinstance(record, Prediction):
            self._log_prediction(record)
        elif isinstance(record, ComparatorOutput):
            self._log_output(record)
        elif isinstance(record, AlarmEvent):
            self._log_events([record])
        else:
            raise TypeError(f'unknown record type {type(record).__name__}')

    def _series(self, entity, stamp_ns, value, kind=SCALAR):
        """
        Log one row of a time series: a SCALAR, or an order-track POINT (x, y).

        With ``column_rows`` the row waits in a column sent when full.
        """
        if not self.column_rows:
            self.rec.set_time('stamp', timestamp=_stamp(stamp_ns))
            self.rec.log(entity, rr.Scalars(value) if kind is SCALAR else
                         rr.Points2D([value], radii=TRACK_RADIUS))
            return
        self._columns.add(entity, kind, stamp_ns, value)

    def flush_columns(self) -> None:
        """Send every pending row (offline; :meth:`close` calls it)."""
        self._columns.flush()

    def _log_speed(self, sample):
        """Log every shaft speed in rpm."""
        for name, omega in zip(sample.names, sample.velocity_rad_s):
            self._series(f'speed/{name}', sample.stamp_ns, float(omega) * RPM_PER_RAD_S)

    def _log_signal(self, block):
        """Log the time signal of every channel, decimated to about ``decimate_hz``."""
        step, period_ns = signal_decimation(block.sample_rate_hz, self.decimate_hz)
        self._log_decimated(DecimatedSignal(block.stamp_ns, period_ns, block.channels,
                                            block.samples[::step]))

    def _log_decimated(self, signal):
        """Log a decimated time signal (one column send per channel)."""
        if signal.channels != self._channels:
            self._channels = tuple(signal.channels)
            if self._orders:
                self.rec.send_blueprint(blueprint(self._channels, self._orders))
        index = [time_column(signal.stamp_ns + np.arange(signal.samples.shape[0]) *
                             signal.period_ns)]
        for i, name in enumerate(signal.channels):
            self.rec.send_columns(f'signal/{name}', indexes=index,
                                  columns=rr.Scalars.columns(scalars=signal.samples[:, i]))

    def _plot_root(self, entity, x_max, y_max):
        """Flip y up and scale y so an x_max by y_max plot shows square; return the y scale."""
        scale = x_max / y_max if y_max > 0 else 1.0
        self.rec.log(entity, rr.Transform3D(scale=[1.0, -scale, 1.0]), static=True)
        return scale

    def _log_prediction(self, prediction):
        """Log the predicted Campbell diagram: modes, order lines, critical speeds, range."""
        camp = prediction.campbell
        speeds = np.asarray(camp.speeds_rpm, dtype=float)
        if speeds.size == 0:
            return
        f_max = CAMPBELL_HEADROOM * max((float(np.max(m.frequency_hz)) for m in camp.modes),
                                        default=100.0)
        self._campbell_top_hz = f_max
        rpm_max = float(speeds[-1])
        self._plot_root('campbell', rpm_max, f_max)
        for m in camp.modes:
            self.rec.log(f'campbell/modes/{m.index}', rr.LineStrips2D(
                [np.column_stack([speeds, m.frequency_hz])],
                labels=[f'mode {m.index} {m.family} {m.whirl}'], radii=rr.Radius.ui_points(1.5)),
                static=True)
        for order in camp.orders:
            rpm_end = min(rpm_max, f_max * 60.0 / order)
            self.rec.log(f'campbell/orders/{order_name(order)}', rr.LineStrips2D(
                [[[0.0, 0.0], [rpm_end, order * rpm_end / 60.0]]], labels=[order_name(order)],
                colors=[[150, 150, 150]], radii=rr.Radius.ui_points(1.0)), static=True)
        cs = prediction.critical_speeds
        self.rec.log('campbell/critical_speeds', rr.Points2D(
            [[c.rpm, c.frequency_hz] for c in cs] or np.zeros((0, 2)),
            labels=[f'{c.rpm:.0f} rpm' for c in cs], colors=[[255, 80, 0]],
            radii=rr.Radius.ui_points(4.0)), static=True)
        lo, hi = camp.operating_range_rpm
        if math.isfinite(lo) and math.isfinite(hi):
            self.rec.log('campbell/operating_range', rr.LineStrips2D(
                [[[lo, 0.0], [lo, f_max]], [[hi, 0.0], [hi, f_max]]],
                colors=[[0, 160, 0]], labels=['min', 'max']), static=True)

    def _log_output(self, out):
        """Log spectra, waterfalls, overall levels, order tracks, peaks and events."""
        for frame in out.spectra[-1:]:
            keep = frame.freqs_hz <= self.max_freq_hz
            freqs = frame.freqs_hz[keep]
            amplitudes = frame.amplitude[keep]
            levels_db = _db(amplitudes)
            for i, name in enumerate(out.channels):
                self._columns.add_bars(f'spectrum/{name}', frame.stamp_ns, amplitudes[:, i], freqs)
                self._log_waterfalls(name, levels_db[:, i], out)
        for overall in out.overall[-1:]:
            for o in overall:
                self._series(f'overall/{o.sensor}/velocity_rms_mm_s', o.stamp_ns,
                             float(o.velocity_rms_mm_s))
        for track in out.orders[-1:]:
            self._log_orders(track, out.channels)
        for peaks in out.peaks[-1:]:
            freqs = peaks.freqs_hz[peaks.freqs_hz <= self._campbell_top_hz]
            self._columns.add('campbell/measured_peaks', MEASURED_PEAKS, peaks.stamp_ns, (
                np.column_stack([np.full(freqs.size, peaks.speed_rpm), freqs]), None))
        self._log_events(out.events)

    def _log_waterfalls(self, name, row_db, out):
        """Add a spectrum row to the time waterfall and its speed bin; log both when due."""
        if row_db.size > WATERFALL_BINS:
            # The loudest of each group of bins: an image this wide shows every line anyway.
            group = -(-row_db.size // WATERFALL_BINS)
            padded = np.pad(row_db, (0, -row_db.size % group), constant_values=-np.inf)
            row_db = padded.reshape(-1, group).max(axis=1)
        rows = self._waterfall.setdefault(name, deque(maxlen=self.waterfall_rows))
        rows.append(row_db.astype(np.float16))
        rpm = out.overall[-1][0].speed_rpm if out.overall and out.overall[-1] else math.nan
        grid = self._speed_waterfall.get(name)
        if math.isfinite(rpm) and self.speed_edges.size >= 2:
            if grid is None or grid.shape[1] != row_db.size:
                grid = np.full((self.speed_edges.size, row_db.size), np.nan, np.float32)
                self._speed_waterfall[name] = grid
            k = min(max(int(np.searchsorted(self.speed_edges, rpm)) - 1, 0), grid.shape[0] - 1)
            grid[k] = row_db
        stamp = out.spectra[-1].stamp_ns
        last = self._waterfall_logged_ns.get(name)
        if last is not None and 0 <= stamp - last < self.waterfall_period_ns:
            return
        self._waterfall_logged_ns[name] = stamp
        self._columns.add(f'waterfall/time/{name}', TIME_WATERFALL, stamp, np.stack(rows))
        if grid is not None:
            self._columns.add(f'waterfall/speed/{name}', SPEED_WATERFALL, stamp, np.nan_to_num(
                grid, nan=float(np.nanmin(grid))).astype(np.float16))

    def _log_orders(self, track, channels):
        """Log order amplitudes (mm/s peak) against time and against speed."""
        if not self._tracks_scaled:
            self._plot_root('order_tracks', max(float(self.speed_edges[-1]), 1.0), 10.0)
            self._tracks_scaled = True
        if tuple(track.orders) != self._orders or tuple(channels) != self._channels:
            # The layout colours each order's series and names the colours in the titles, so
            # it waits for the orders: a viewer given two layouts in a row may show either.
            # The channels come with them (the signal, logged later, then changes nothing).
            self._orders = tuple(float(o) for o in track.orders)
            self._channels = tuple(channels)
            self.rec.send_blueprint(blueprint(self._channels, self._orders))
        omega = track.speed_rpm / RPM_PER_RAD_S
        velocity = track.amplitude / (track.orders[:, None] * omega) * 1e3
        shown = track.orders[track.orders * track.speed_rpm / 60.0 <= self._campbell_top_hz]
        self._columns.add('campbell/operating_point', OPERATING_POINT, track.stamp_ns, (
            np.column_stack([np.full(shown.size, track.speed_rpm),
                             shown * track.speed_rpm / 60.0]), [order_name(o) for o in shown]))
        for i, name in enumerate(channels):
            for j, order in enumerate(track.orders):
                value = float(velocity[j, i])
                self._series(f'orders/{name}/{order_name(order)}', track.stamp_ns, value)
                self._series(f'order_tracks/{name}/{order_name(order)}', track.stamp_ns,
                             (float(track.speed_rpm), value), POINT)

    def _log_events(self, events):
        """Log alarm events to the alarm log."""
        for event in events:
            self._columns.add('alarms/log', TEXT, event.stamp_ns, (
                f'[{event.source}] {event.message}',
                TEXT_LEVEL.get(event.level) or rr.TextLogLevel(f'LEVEL {event.level}')))
