"""
The order-tracking side of a replay, in this process or in a forked second one.

:class:`OrderReplay` tracks the orders in the shaft-angle domain and keeps
the speed statistics; it needs nothing of the alarm side, so
:class:`OrderProcess` can run it in a second process that reads the
recording itself and sends its :class:`OrderPart` back through a pipe.
"""
from dataclasses import dataclass
import math
import multiprocessing
import os
import signal
from typing import Optional

import numpy as np
from rotor_model.errors import RotorModelError
from rotor_model.units import NS, RPM_PER_RAD_S
from rotor_monitor.alarms import SensorHealthMonitor
from rotor_monitor.analysis.order_store import OrderSpectrumStore, OrderTrackStore, SpeedBins
from rotor_monitor.analysis.order_tracking import OrderPoint, OrderTracker, OrderTrackerOutput
from rotor_monitor.ingest.can_codec import RigCodec
from rotor_monitor.offline.forking import end_with_parent
from rotor_monitor.offline.gate import InputGate
from rotor_monitor.offline.reading import recording_pump, RecordingOpener
from rotor_monitor.offline.sensor_problems import SensorProblems
from rotor_monitor.offline.series import DecimatedSeries
from rotor_monitor.offline.settings import ReplaySettings, top_rpm, tracked_orders
from rotor_monitor.records import Prediction, SpeedSample, VibrationBlock

# Reference speeds buffered before they are binned in one go (np.bincount).
SPEED_BATCH = 4096
# Order points buffered before they are added to the store in one go (np.add.at).
POINT_BATCH = 512
# Time samples the order tracker resamples at once (about 4 blocks of 4096): the per-call
# cost dominates a block's resampling.
RESAMPLE_SAMPLES = 16384


@dataclass(frozen=True, kw_only=True)
class OrderPart:
    """
    What the order-tracking side of a replay found (see :class:`OrderReplay`).

    ``store`` / ``order_map`` OrderTrackStore and OrderSpectrumStore
    (``order_map`` None without vibration); ``time_at_speed_s`` (n_bins,)
    over ``speed_bins``; ``speed`` DecimatedSeries of the reference speed
    (rpm); ``speed_range_rpm`` (min, max) measured, (0, 0) without speed;
    ``counters`` the tracker's.
    """

    store: OrderTrackStore
    order_map: Optional[OrderSpectrumStore]
    speed_bins: SpeedBins
    time_at_speed_s: np.ndarray
    speed: DecimatedSeries
    speed_range_rpm: tuple[float, float]
    counters: dict[str, int]


@dataclass
class _SpeedRows:
    """Reference speeds not yet binned, and the last binned one (the next interval's start)."""

    stamps_ns: list[int]
    rpm: list[float]
    tail: Optional[tuple[int, float]] = None


class _PointRows:
    """
    Order points not yet in the store: added POINT_BATCH at a time, in their order.

    OrderTrackStore.add_points accumulates point after point, so a batch
    gives the sums of one call per block; ``valid`` rows as it takes them.
    """

    def __init__(self) -> None:
        """Start empty."""
        self.points: list[OrderPoint] = []
        self.valid: list[np.ndarray] = []
        self.channels: tuple[str, ...] = ()

    def add(self, points: list[OrderPoint], channels: tuple[str, ...],
            valid: Optional[np.ndarray], store: OrderTrackStore) -> None:
        """Queue ``points`` of ``channels`` (``valid`` (n_points, n_channels) or None)."""
        if channels != self.channels:
            self.flush(store)
            self.channels = channels
        self.points.extend(points)
        self.valid.append(valid if valid is not None else np.ones((len(points), len(channels)),
                                                                  bool))
        if len(self.points) >= POINT_BATCH:
            self.flush(store)

    def flush(self, store: OrderTrackStore) -> None:
        """Add the queued points to ``store``."""
        if self.points:
            store.add_points(self.points, self.channels, np.concatenate(self.valid))
        self.points, self.valid = [], []


class OrderReplay:
    """
    Shaft-angle order tracking and speed statistics of a replay.

    Fed the same records as the alarm side, in the same order. Its own
    SensorHealthMonitor finds the same sensor problems as the comparator's,
    whose order-point columns it drops.
    """

    def __init__(self, prediction: Prediction, settings: ReplaySettings):
        """Track the orders of ``prediction`` and ``settings`` (:func:`tracked_orders`)."""
        cfg = settings.comparator
        self.orders = tracked_orders(prediction, settings)
        self.tracker = OrderTracker(self.orders, settings.order_tracking, cfg.reference_shaft)
        self.tracker.resample_samples = RESAMPLE_SAMPLES
        top = top_rpm(prediction)
        self.max_rpm = settings.max_speed_factor * top
        self.speed_bins = SpeedBins(settings.order_tracking.min_speed_rpm, 1.5 * top,
                                    settings.speed_bin_pct)
        self.map_bins = SpeedBins(settings.order_tracking.min_speed_rpm, 1.5 * top, 2.0)
        self.time_at_speed = np.zeros(self.speed_bins.count)
        self.problems = SensorProblems(SensorHealthMonitor(cfg.health),
                                       settings.order_tracking.revolutions)
        self.store = OrderTrackStore(self.orders, (), self.speed_bins)
        self.order_map: Optional[OrderSpectrumStore] = None
        self.channels: tuple[str, ...] = ()
        self.speed = DecimatedSeries(1)
        self._stale_ns = cfg.critical.stale_timeout_s * NS
        self._speed_range = (math.inf, -math.inf)
        self._rows = _SpeedRows([], [])
        self._points = _PointRows()

    def on_speed(self, sample: SpeedSample) -> None:
        """Feed one SpeedSample to the order tracker and the speed statistics."""
        # Offline no latency to keep: the speed sample only extends the angle; the vibration
        # blocks resample (RESAMPLE_SAMPLES at a time): far fewer calls, of mostly fixed cost.
        omega = self.tracker.record_speed(sample)
        if math.isfinite(omega):
            rows = self._rows
            rows.stamps_ns.append(sample.stamp_ns)
            rows.rpm.append(omega * RPM_PER_RAD_S)
            if len(rows.stamps_ns) >= SPEED_BATCH:
                self._flush_speed()

    def on_speeds(self, times_ns: list[int], samples: list[SpeedSample]) -> None:
        """Feed SpeedSamples (their recording times unused: no clock here), as on_speed each."""
        record, rows = self.tracker.record_speed, self._rows
        for sample in samples:
            omega = record(sample)
            if math.isfinite(omega):
                rows.stamps_ns.append(sample.stamp_ns)
                rows.rpm.append(omega * RPM_PER_RAD_S)
                if len(rows.stamps_ns) >= SPEED_BATCH:
                    self._flush_speed()
                    rows = self._rows

    def _flush_speed(self) -> None:
        """
        Add the buffered reference speeds to the time at speed, speed range and history.

        In batches (np.bincount) rather than per sample; the time between two
        samples no more than the stale timeout apart counts at the first one's speed.
        """
        rows = self._rows
        if not rows.stamps_ns:
            return
        t, rpm = np.array(rows.stamps_ns, np.int64), np.array(rows.rpm)
        previous = rows.tail
        self._rows = _SpeedRows([], [], (int(t[-1]), float(rpm[-1])))
        prev_t = np.concatenate([[previous[0] if previous else t[0]], t[:-1]])
        prev_rpm = np.concatenate([[previous[1] if previous else math.nan], rpm[:-1]])
        dt_ns = t - prev_t
        bins = np.asarray(self.speed_bins.index(prev_rpm))
        use = (dt_ns > 0) & (dt_ns <= self._stale_ns) & (bins >= 0)
        self.time_at_speed += np.bincount(bins[use], weights=dt_ns[use] / NS,
                                          minlength=self.speed_bins.count)
        self._speed_range = (min(self._speed_range[0], float(rpm.min())),
                             max(self._speed_range[1], float(rpm.max())))
        self.speed.extend(t, rpm[:, None])

    def on_vibration(self, block: VibrationBlock) -> None:
        """Feed one VibrationBlock to the health check and the order tracker."""
        self.problems.health.check_block(block)
        self.problems.update(block, block.stamp_ns + block.duration_ns)
        if tuple(block.channels) != self.channels:
            self.channels = tuple(dict.fromkeys(self.channels + tuple(block.channels)))
            if self.order_map is None:
                self._points.flush(self.store)
                self.store = OrderTrackStore(self.orders, self.channels, self.speed_bins)
                self.order_map = OrderSpectrumStore(self.channels, self.map_bins)
        if self.problems.by_channel:
            # Points checked against the problems of their own time: resample every block.
            self.tracker.resample_samples = 0
        self._add(self.tracker.on_vibration(block))

    def _add(self, tracked: OrderTrackerOutput) -> None:
        """Add the points (columns of bad sensors dropped) and spectra the tracker gave."""
        if tracked.points:
            valid = None if not self.problems.by_channel else np.array(
                [self.problems.valid(point, self.tracker.channels) for point in tracked.points])
            self._points.add(tracked.points, self.tracker.channels, valid, self.store)
        if self.order_map is not None:
            for spectrum in tracked.spectra:
                self.order_map.add(spectrum, self.tracker.channels)

    def part(self) -> OrderPart:
        """Return the OrderPart found so far."""
        self._add(self.tracker.flush())
        self._flush_speed()
        self._points.flush(self.store)
        seen = math.isfinite(self._speed_range[0])
        return OrderPart(store=self.store, order_map=self.order_map, speed_bins=self.speed_bins,
                         time_at_speed_s=self.time_at_speed, speed=self.speed,
                         speed_range_rpm=self._speed_range if seen else (0.0, 0.0),
                         counters=dict(self.tracker.counters))


def track_orders(bag: str, codec: RigCodec, settings: ReplaySettings,
                 orders: OrderReplay) -> OrderPart:
    """Read ``bag`` into the OrderReplay ``orders`` (behind its own InputGate); return its part."""
    gate = InputGate(settings.comparator.stamps, settings.comparator.reference_shaft,
                     orders.max_rpm)
    pump = recording_pump(RecordingOpener(bag, settings), codec, gate, orders.on_speed,
                          orders.on_vibration, on_speeds=orders.on_speeds)
    while pump.step(timeout=0.0, batch=1024):
        pass
    return orders.part()


def _order_worker(conn, bag, codec, settings, orders, parent_pid):
    """Second process: :func:`track_orders`, the OrderPart sent back through ``conn``."""
    # Ctrl-C is the parent's to handle (it stops this process): no second traceback here.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    end_with_parent(parent_pid)
    try:
        conn.send(('ok', track_orders(bag, codec, settings, orders)))
    except Exception as err:  # noqa: B902 - any failure goes back to the parent as text
        conn.send(('error', f'{type(err).__name__}: {err}'))
    finally:
        conn.close()


class OrderProcess:
    """
    The order-tracking side in a forked process reading the recording alongside.

    Fork before any thread starts (progress bar, Rerun). Raises OSError when
    no process is to be had (limits).
    """

    def __init__(self, bag: str, codec: RigCodec, settings: ReplaySettings,
                 orders: OrderReplay):
        """Start tracking ``orders`` over ``bag`` in a child process."""
        context = multiprocessing.get_context('fork')
        self._conn, child = context.Pipe(duplex=False)
        self._process = context.Process(target=_order_worker, name='replay-orders',
                                        args=(child, bag, codec, settings, orders, os.getpid()),
                                        daemon=True)
        self._process.start()
        child.close()

    def part(self) -> OrderPart:
        """Wait for the OrderPart (RotorModelError if the process failed)."""
        try:
            status, value = self._conn.recv()
        except Exception as err:  # noqa: B902 - killed mid-send: EOF, a short read, bad pickle
            self._process.join()
            status = 'error'
            value = f'it ended without a result (exit code {self._process.exitcode}; ' \
                f'{type(err).__name__})'
        self._process.join()
        if status != 'ok':
            raise RotorModelError(f'replay order tracking process failed: {value}')
        return value

    def close(self) -> None:
        """Stop the process if it still runs (the replay failed)."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._conn.close()
