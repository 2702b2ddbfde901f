"""
Offline replay of a recorded test against the predictions (no ROS graph).

:func:`replay` reads a bag (``.db3`` / ``.mcap``, our ``speed`` /
``vibration`` topics or raw ros2_socketcan frames decoded through the DBC)
through the ingest's own :class:`~rotor_monitor.ingest.pump.IngestPump`,
:class:`~rotor_monitor.ingest.sources.BagSource` and
:class:`~rotor_monitor.ingest.block_assembler.BlockAssembler`, as fast as the
machine allows, and feeds every record to the live node's
:class:`~rotor_monitor.analysis.comparator.Comparator` in recording order, with the
node's 0.1 s clock ticks at bag time, and the prediction passed through the
``model/*`` message codecs as the node receives it: the alarm history is the
one the live node would have raised.

Beside the comparator it runs the computed order tracking
(:mod:`rotor_monitor.analysis.order_tracking`) and keeps, in memory that does not
grow with the bag: order tracks and order spectra binned by speed, a
cascade of the comparator's spectra against speed, a histogram of the
measured spectral peaks on the Campbell plane, the time spent at each speed,
decimated speed and overall-level histories, and what was missing (stream
gaps, speed gaps, sensor problems by channel and time, a damaged end). At the
end the measured resonances are identified and paired with the predicted
critical speeds (:mod:`rotor_monitor.analysis.resonance`).

Input cannot commit unbounded work: an :class:`_InputGate` in front of both
sides rejects, and counts per topic, records stamped far from the recording
time (a :class:`~rotor_monitor.ingest.stamp_window.StampWindow`) and reference
speeds far above the prediction's speed grid; the clock ticks over a long
silence are bounded. :func:`staged_report` writes the report folder
atomically and turns SIGTERM into a clean stop like Ctrl-C.
"""
from contextlib import contextmanager
import ctypes
from dataclasses import dataclass, field, replace
import hashlib
import math
import multiprocessing
import os
from pathlib import Path
import shutil
import signal
import sys
import tempfile
import threading
import time

import numpy as np
from rosbags.rosbag2 import Reader
from rotor_model.config import load_config
from rotor_model.errors import RotorModelError
from rotor_monitor.alarms import SensorHealthMonitor
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig
from rotor_monitor.analysis.order_store import OrderSpectrumStore, OrderTrackStore, SpeedBins
from rotor_monitor.analysis.order_tracking import OrderTracker, OrderTrackingConfig
from rotor_monitor.analysis.prediction import as_received, compute_prediction, RPM_PER_RAD_S
from rotor_monitor.analysis.resonance import identify, ResonanceConfig
from rotor_monitor.analysis.resonance_pairing import compare, prediction_covering
from rotor_monitor.ingest import sources
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.can_codec import ChannelMap, RigCodec
from rotor_monitor.ingest.pump import FAILED, IngestPump, probe_recording
from rotor_monitor.ingest.stamp_window import JUMPS, StampWindow
from rotor_monitor.records import Prediction, SpeedSample, STALE, VibrationBlock
from rotor_monitor.ros import messages
from rotor_monitor.shipped import config_path
from rotor_monitor.sim.simulator import channel_map_for
from tqdm import tqdm

NS = 1_000_000_000
MAX_EVENTS = 20000
MAX_INTERVALS = 500
SPEED_BATCH = 4096
# Bag time (s) between two spectra (with levels, orders) and two waterfall images in replay.rrd.
RERUN_SPECTRUM_S = 2.0
RERUN_WATERFALL_S = 10.0
# Rows of a time series sent to replay.rrd in one send_columns call (not one log per sample).
RERUN_COLUMN_ROWS = 4096
HEALTH_KEYS = ('nonfinite_blocks', 'clipped_blocks', 'flat_blocks')
# The files a replay writes into its report folder (the folder is replaced as a whole).
REPORT_FILES = ('report.html', 'summary.json', 'replay.rrd')
# Clock ticks run over a silence in the recording at most this long (s); the rest of a longer
# silence is skipped: with no data every source is STALE after the stale timeout anyway.
MAX_TICK_CATCHUP_S = 600.0
RECORDING_TIME = 'recording time'


@dataclass(frozen=True)
class ReplaySettings:
    """
    Settings of a replay.

    ``comparator`` the live node's ComparatorConfig (from its parameters);
    ``order_tracking`` / ``resonance`` the offline analyses; ``n_modes``
    tracked modes of the prediction; ``tick_period_s`` the comparator node's
    timer (0.1 s); ``speed_bin_pct`` width of the order-track speed bins;
    ``cascade_bins`` speed rows of the cascade and ``cascade_max_hz`` its top
    frequency (0 = from the Campbell diagram); ``dbc`` / ``speed_channels``
    / ``vibration_channels`` / ``sample_rate_hz`` decode raw CAN frames
    (defaults: config/rig.dbc and the simulator's map for the rig);
    ``speed_topic`` / ``vibration_topic`` our topics in the bag;
    ``rerun_path`` write the dashboard .rrd there ('' = none);
    ``progress`` show a tqdm bar on stderr; ``parallel`` track orders in a
    second (forked) process reading the bag alongside (same results, two
    cores); ``max_speed_factor`` a reference speed above this many times
    the top of the prediction's speed grid is implausible and rejected.
    """

    comparator: ComparatorConfig = ComparatorConfig()
    order_tracking: OrderTrackingConfig = OrderTrackingConfig()
    resonance: ResonanceConfig = ResonanceConfig()
    n_modes: int = 16
    tick_period_s: float = 0.1
    speed_bin_pct: float = 0.25
    cascade_bins: int = 150
    cascade_max_hz: float = 0.0
    dbc: str = ''
    speed_channels: tuple = ()
    vibration_channels: tuple = ()
    sample_rate_hz: float = 0.0
    speed_topic: str = 'speed'
    vibration_topic: str = 'vibration'
    rerun_path: str = ''
    progress: bool = True
    parallel: bool = True
    max_speed_factor: float = 10.0


class _InputGate:
    """
    What a replay lets through to both of its sides: plausible times and speeds.

    The recording time of each item (the source's clock) must follow the
    previous ones within the comparator's stamp window, and each record's
    stamp must lie within that window of its recording time; a reference
    speed above ``max_rpm`` is implausible. Both processes of a replay build
    the same gate over the same bag, so they drop the same records.
    ``counts`` topic -> {kind: n}.
    """

    def __init__(self, settings: ReplaySettings, max_rpm: float):
        self.recording = StampWindow(settings.comparator.stamps)
        self.stamps = StampWindow(settings.comparator.stamps)
        self.reference_shaft = settings.comparator.reference_shaft
        self.max_rpm = float(max_rpm)
        self.counts = self.stamps.counts
        self._time_kind = ''

    def on_time(self, time_ns: int) -> bool:
        """Check the recording time of the next item; True if the clock may move to it."""
        self._time_kind = self.recording.check(RECORDING_TIME, time_ns)
        if not self._time_kind:
            self.stamps.tick(time_ns)
        return not self._time_kind

    def _reject(self, topic: str, kind: str) -> bool:
        counts = self.counts.setdefault(topic, {})
        counts[kind] = counts.get(kind, 0) + 1
        return False

    def speed(self, sample: SpeedSample) -> bool:
        """Return True if a SpeedSample may be used (else count why not)."""
        if self._time_kind:
            return self._reject(messages.TOPIC_SPEED, self._time_kind)
        if abs(_reference_rpm(sample, self.reference_shaft)) > self.max_rpm:
            return self._reject(messages.TOPIC_SPEED, 'implausible_speed')
        return not self.stamps.check(messages.TOPIC_SPEED, sample.stamp_ns)

    def vibration(self, block: VibrationBlock) -> bool:
        """Return True if a VibrationBlock may be used (else count why not)."""
        if self._time_kind:
            return self._reject(messages.TOPIC_VIBRATION, self._time_kind)
        return not self.stamps.check(messages.TOPIC_VIBRATION, block.stamp_ns)

    def totals(self) -> dict:
        """Return {topic: {kind: n}} of every rejection with a count (for the counters)."""
        out = {topic: {k: n for k, n in kinds.items() if n}
               for topic, kinds in self.counts.items()}
        # A far-off recording time is counted under the topic of its record; only the jumps
        # the recording clock followed are its own.
        jumps = self.recording.counts.get(RECORDING_TIME, {}).get(JUMPS, 0)
        if jumps:
            out[RECORDING_TIME] = {JUMPS: jumps}
        return {topic: kinds for topic, kinds in out.items() if kinds}


def _gate(gate, on_speed, on_vibration, on_time=None):
    """Return the pump callbacks (speed, vibration, time) behind ``gate``."""
    def speed(sample):
        if gate.speed(sample):
            on_speed(sample)

    def vibration(block):
        if gate.vibration(block):
            on_vibration(block)

    def clock(time_ns):
        if gate.on_time(time_ns) and on_time is not None:
            on_time(time_ns)
    return speed, vibration, clock


class DecimatedSeries:
    """
    A time history that keeps at most ``capacity`` rows whatever its length.

    Rows (t_ns, values (n,)) are appended; when full every other row is
    dropped and only every 2nd, 4th ... new row is kept.
    """

    def __init__(self, width, capacity=4000):
        """Hold rows of ``width`` values (float64)."""
        self.t = np.zeros(capacity, np.int64)
        self.values = np.full((capacity, width), np.nan)
        self.size = 0
        self.stride = 1
        self._seen = 0

    def append(self, stamp_ns, values):
        """Append one row unless the current stride skips it."""
        self._seen += 1
        if (self._seen - 1) % self.stride:
            return
        if self.size == self.t.size:
            half = self.size // 2
            self.t[:half] = self.t[0:self.size:2][:half]
            self.values[:half] = self.values[0:self.size:2][:half]
            self.size = half
            self.stride *= 2
        self.t[self.size] = stamp_ns
        self.values[self.size] = values
        self.size += 1

    def extend(self, stamps_ns, values):
        """
        Append rows ``stamps_ns`` (n,) int64, ``values`` (n, width): as n calls of :meth:`append`.

        The rows each stride keeps are picked by slicing, not one call per row.
        """
        n, i = len(stamps_ns), 0
        while i < n:
            first = i + (-self._seen) % self.stride
            if first >= n:
                break
            if self.size == self.t.size:
                # The kept row that finds the buffer full: compact, then store it (as append).
                self._seen += first - i
                self.append(stamps_ns[first], values[first])
                i = first + 1
                continue
            picks = np.arange(first, n, self.stride)[:self.t.size - self.size]
            self.t[self.size:self.size + picks.size] = stamps_ns[picks]
            self.values[self.size:self.size + picks.size] = values[picks]
            self.size += picks.size
            last = int(picks[-1]) + 1
            self._seen += last - i
            i = last
        self._seen += n - i

    def widen(self, width):
        """Grow to ``width`` values per row (new columns NaN in the rows so far)."""
        extra = width - self.values.shape[1]
        if extra > 0:
            self.values = np.hstack([self.values, np.full((self.values.shape[0], extra), np.nan)])

    def rows(self):
        """Return (t_ns (k,), values (k, width))."""
        return self.t[:self.size].copy(), self.values[:self.size].copy()


class Intervals:
    """Merged time intervals (ns) with a total, capped at MAX_INTERVALS entries."""

    def __init__(self, join_ns=0):
        """Intervals closer than ``join_ns`` are merged."""
        self.join_ns = int(join_ns)
        self.spans = []
        self.total_ns = 0
        self.dropped = 0

    def add(self, start_ns, end_ns):
        """Add [start_ns, end_ns]."""
        start_ns, end_ns = int(start_ns), int(end_ns)
        if end_ns < start_ns:
            return
        if self.spans and start_ns - self.spans[-1][1] <= self.join_ns:
            last = self.spans[-1]
            self.total_ns += max(0, end_ns - max(last[1], start_ns))
            last[1] = max(last[1], end_ns)
            return
        self.total_ns += end_ns - start_ns
        if len(self.spans) < MAX_INTERVALS:
            self.spans.append([start_ns, end_ns])
        else:
            self.dropped += 1

    def overlaps(self, start_ns, end_ns):
        """Return True if [start_ns, end_ns] touches the last few intervals."""
        return any(a <= end_ns and start_ns <= b for a, b in self.spans[-4:])


@dataclass
class Cascade:
    """
    Spectra against speed: mean amplitude per linear speed bin.

    ``edges_rpm`` (n_bins + 1,), ``freqs_hz`` (n_freq,), ``amplitude_sum``
    (n_bins, n_freq, n_channels) of peak m/s^2, ``count`` (n_bins,);
    ``peaks`` (n_bins, n_peak_bins) counts of measured spectral peaks on the
    Campbell plane with ``peak_edges_hz`` (n_peak_bins + 1,).
    """

    edges_rpm: np.ndarray
    freqs_hz: np.ndarray = None
    amplitude_sum: np.ndarray = None
    count: np.ndarray = None
    peak_edges_hz: np.ndarray = None
    peaks: np.ndarray = None
    channels: tuple = ()
    skipped: int = 0

    def add(self, frame, rpm, channels):
        """Add one SpectrumFrame taken at ``rpm`` (columns ``channels``)."""
        i = int(np.searchsorted(self.edges_rpm, rpm, side='right')) - 1
        if not 0 <= i < self.edges_rpm.size - 1:
            return
        if self.freqs_hz is None:
            keep = frame.freqs_hz <= self.peak_edges_hz[-1]
            self.freqs_hz = frame.freqs_hz[keep]
            self.channels = tuple(channels)
            self.amplitude_sum = np.zeros((self.edges_rpm.size - 1, self.freqs_hz.size,
                                           len(channels)))
            self.count = np.zeros(self.edges_rpm.size - 1, np.int64)
        if tuple(channels) != self.channels or frame.freqs_hz.size < self.freqs_hz.size or \
                frame.freqs_hz[1] != self.freqs_hz[1]:
            self.skipped += 1
            return
        self.amplitude_sum[i] += frame.amplitude[:self.freqs_hz.size]
        self.count[i] += 1

    def add_peaks(self, rpm, freqs_hz):
        """Count measured peak frequencies ``freqs_hz`` (k,) seen at ``rpm``."""
        i = int(np.searchsorted(self.edges_rpm, rpm, side='right')) - 1
        if not 0 <= i < self.edges_rpm.size - 1 or not np.size(freqs_hz):
            return
        j = np.searchsorted(self.peak_edges_hz, freqs_hz, side='right') - 1
        j = j[(j >= 0) & (j < self.peak_edges_hz.size - 1)]
        np.add.at(self.peaks[i], j, 1)


@dataclass
class Coverage:
    """
    What the bag held and what was missing.

    Times in ns; ``stream_gaps`` holes in the vibration stream,
    ``speed_gaps`` speed silent longer than the stale timeout,
    ``sensor_problems`` channel -> {kind: Intervals} (NaN/inf, clipped,
    flat-lined), ``channel_time_ns`` channel -> time with data,
    ``damaged`` the source's error text when the bag ended in damage.
    """

    first_ns: int = None
    last_ns: int = None
    vibration_first_ns: int = None
    vibration_last_ns: int = None
    speed_first_ns: int = None
    speed_last_ns: int = None
    stream_gaps: Intervals = field(default_factory=Intervals)
    speed_gaps: Intervals = field(default_factory=Intervals)
    sensor_problems: dict = field(default_factory=dict)
    channel_time_ns: dict = field(default_factory=dict)
    damaged: str = ''
    blocks: int = 0
    speed_samples: int = 0


@dataclass
class ReplayResult:
    """
    Everything a replay found, for the report and summary.json.

    ``prediction`` the Prediction used; ``resonances`` MeasuredResonance
    list; ``comparisons`` CriticalSpeedComparison list; ``unpaired``
    measured resonances no prediction explains; ``events`` AlarmEvent list;
    ``statuses`` the final AlarmStatus list; ``store`` / ``order_map`` the
    OrderTrackStore and OrderSpectrumStore; ``cascade``; ``speed`` and
    ``overall`` DecimatedSeries (rpm; velocity RMS mm/s per channel);
    ``time_at_speed_s`` (n_bins,) over ``speed_bins``; ``coverage``;
    ``provenance`` dict; ``counters`` dict of counts; ``wall_s`` run time.
    """

    prediction: Prediction
    resonances: list
    comparisons: list
    unpaired: list
    events: list
    statuses: list
    store: OrderTrackStore | None
    order_map: OrderSpectrumStore | None
    cascade: Cascade
    speed: DecimatedSeries
    overall: DecimatedSeries
    channels: tuple
    speed_bins: SpeedBins
    time_at_speed_s: np.ndarray
    coverage: Coverage
    provenance: dict
    counters: dict
    measured_range_rpm: tuple
    wall_s: float

    @property
    def duration_s(self):
        """Return the time span (s) of the data that was read."""
        c = self.coverage
        return 0.0 if c.first_ns is None else (c.last_ns - c.first_ns) / NS

    def time_between(self, low_rpm, high_rpm):
        """Return the time (s) the reference speed spent in [low_rpm, high_rpm]."""
        centres = self.speed_bins.centres_rpm
        return float(self.time_at_speed_s[(centres >= low_rpm) & (centres <= high_rpm)].sum())


def sha256_of(path):
    """Return the hex sha256 of a file."""
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for chunk in iter(lambda: stream.read(1 << 20), b''):
            digest.update(chunk)
    return digest.hexdigest()


def bag_provenance(path):
    """
    Return a dict describing a bag: files (name, bytes), topics, counts, time span.

    The bag's own metadata is read with rosbags; a bag too damaged for that
    says so in ``metadata_error`` (the replay then scans it record by record).
    """
    path = Path(path)
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
    info = {'path': str(path), 'files': [{'name': p.name, 'bytes': p.stat().st_size}
                                         for p in files],
            'topics': [], 'start_ns': None, 'end_ns': None, 'message_count': None,
            'metadata_error': ''}
    if sources.log_suffix(path):  # a CAN log: its frames are counted by the source
        return info
    try:
        with Reader(path) as reader:
            info['topics'] = [{'topic': c.topic, 'type': c.msgtype, 'messages': c.msgcount}
                              for c in reader.connections]
            info['start_ns'], info['end_ns'] = int(reader.start_time), int(reader.end_time)
            info['message_count'] = int(reader.message_count)
    except Exception as err:  # noqa: B902 - a damaged bag fails in its storage plugin's ways
        info['metadata_error'] = f'{type(err).__name__}: {err}'
    return info


def _codec(settings, rig):
    """Return the RigCodec for raw CAN frames in the bag (DBC + channel map)."""
    dbc = settings.dbc or config_path('rig.dbc')
    if settings.speed_channels or settings.vibration_channels:
        channel_map = ChannelMap.parse(settings.speed_channels, settings.vibration_channels,
                                       settings.sample_rate_hz)
    else:
        channel_map = channel_map_for(rig, sample_rate_hz=settings.sample_rate_hz)
    return RigCodec.from_file(dbc, channel_map), dbc


class SensorProblems:
    """
    Per-channel problem intervals from a SensorHealthMonitor's counters.

    ``by_channel`` channel -> {kind: Intervals} of the blocks with NaN/inf,
    clipped or flat-lined samples (HEALTH_KEYS); :meth:`update` after the
    monitor checked a block; :meth:`valid` which channels of an order point
    had no problem during its revolutions.
    """

    def __init__(self, health, revolutions):
        """Watch ``health``; order points span ``revolutions`` shaft revolutions."""
        self.health = health
        self.revolutions = revolutions
        self.by_channel = {}
        self._seen = {}

    def update(self, block, end_ns):
        """Turn counter increases since the last block into intervals [stamp, end_ns]."""
        for name in block.channels:
            counters = self.health.counters(name)
            counts = [counters[k] for k in HEALTH_KEYS]
            before = self._seen.get(name, [0] * len(HEALTH_KEYS))
            for kind, now, was in zip(HEALTH_KEYS, counts, before):
                if now > was:
                    problems = self.by_channel.setdefault(name, {})
                    problems.setdefault(kind, Intervals(join_ns=NS // 10)).add(
                        block.stamp_ns, end_ns)
            self._seen[name] = counts

    def valid(self, point, channels):
        """Return (n_channels,) bool: ``channels`` of an OrderPoint free of problems."""
        half_ns = int(0.5 * self.revolutions * 60.0 / max(point.speed_rpm, 1e-9) * NS)
        return np.array([not any(iv.overlaps(point.stamp_ns - half_ns, point.stamp_ns + half_ns)
                                 for iv in self.by_channel.get(name, {}).values())
                         for name in channels])


def _reference_rpm(sample, reference_shaft):
    """Return the reference shaft's speed (rpm) in a SpeedSample, NaN when it has none."""
    names = sample.names
    if not names or (reference_shaft and reference_shaft not in names):
        return math.nan
    index = names.index(reference_shaft) if reference_shaft else 0
    return float(sample.velocity_rad_s[index]) * RPM_PER_RAD_S


def _replay_orders(prediction, settings):
    """Orders tracked offline: 1x, the prediction's and the configured, up to max_order."""
    orders = sorted({1.0, *(float(o) for o in prediction.campbell.orders),
                     *settings.comparator.orders})
    return [o for o in orders if o <= settings.order_tracking.max_order]


def _top_rpm(prediction):
    """Return the highest speed (rpm) of the Campbell grid and the operating range."""
    campbell = prediction.campbell
    return max(float(np.max(campbell.speeds_rpm)), campbell.operating_range_rpm[1])


@dataclass
class OrderPart:
    """
    What the order-tracking side of a replay found (see :class:`_OrderReplay`).

    ``store`` / ``order_map`` OrderTrackStore and OrderSpectrumStore (None
    without vibration); ``time_at_speed_s`` (n_bins,) over ``speed_bins``;
    ``speed`` DecimatedSeries of the reference speed (rpm); ``speed_range_rpm``
    (min, max) measured, (0, 0) without speed; ``counters`` the tracker's.
    """

    store: object
    order_map: object
    speed_bins: SpeedBins
    time_at_speed_s: np.ndarray
    speed: DecimatedSeries
    speed_range_rpm: tuple
    counters: dict


class _OrderReplay:
    """
    The order-tracking side of a replay: shaft-angle order tracking and speed statistics.

    Fed the same records as the alarm side (:class:`_AlarmReplay`), it needs
    nothing of it, so it can run in a second process reading the bag itself.
    Its own SensorHealthMonitor (the comparator's config, the same blocks)
    finds the same sensor problems, whose order-point columns it drops.
    """

    def __init__(self, prediction, settings):
        self.settings = settings
        cfg = settings.comparator
        self.orders = _replay_orders(prediction, settings)
        self.tracker = OrderTracker(self.orders, settings.order_tracking, cfg.reference_shaft)
        # Offline no latency to keep: only vibration blocks resample (what the speed covers
        # by then), never a speed sample; far fewer calls, each of mostly fixed cost.
        self.tracker.min_chunk = math.inf
        top_rpm = _top_rpm(prediction)
        self.max_rpm = settings.max_speed_factor * top_rpm
        self.speed_bins = SpeedBins(settings.order_tracking.min_speed_rpm, 1.5 * top_rpm,
                                    settings.speed_bin_pct)
        self.map_bins = SpeedBins(settings.order_tracking.min_speed_rpm, 1.5 * top_rpm, 2.0)
        self.time_at_speed = np.zeros(self.speed_bins.count)
        self.problems = SensorProblems(SensorHealthMonitor(cfg.health),
                                       settings.order_tracking.revolutions)
        self.store = None
        self.order_map = None
        self.channels = ()
        self.speed = DecimatedSeries(1)
        self._stale_ns = cfg.critical.stale_timeout_s * NS
        self._speed_seen = False
        self._speed_range = [math.inf, -math.inf]
        self._speed_rows = ([], [])
        self._speed_tail = None

    def on_speed(self, sample):
        """Feed one SpeedSample to the order tracker and the speed statistics."""
        self.tracker.on_speed(sample)  # records the angle (min_chunk = inf: no points here)
        rpm = _reference_rpm(sample, self.settings.comparator.reference_shaft)
        if math.isfinite(rpm):
            self._speed_seen = True
            self._speed_rows[0].append(sample.stamp_ns)
            self._speed_rows[1].append(rpm)
            if len(self._speed_rows[0]) >= SPEED_BATCH:
                self._flush_speed()

    def _flush_speed(self):
        """
        Add the buffered reference speeds to the time at speed, speed range and history.

        In batches (np.bincount) rather than per sample; the time between two
        samples no more than the stale timeout apart counts at the first one's speed.
        """
        stamps, rpms = self._speed_rows
        if not stamps:
            return
        t, rpm = np.array(stamps, np.int64), np.array(rpms)
        self._speed_rows = ([], [])
        previous = self._speed_tail
        self._speed_tail = (int(t[-1]), float(rpm[-1]))
        prev_t = np.concatenate([[previous[0] if previous else t[0]], t[:-1]])
        prev_rpm = np.concatenate([[previous[1] if previous else math.nan], rpm[:-1]])
        dt_ns = t - prev_t
        bins = self.speed_bins.index(prev_rpm)
        use = (dt_ns > 0) & (dt_ns <= self._stale_ns) & (bins >= 0)
        self.time_at_speed += np.bincount(bins[use], weights=dt_ns[use] / NS,
                                          minlength=self.speed_bins.count)
        self._speed_range = [min(self._speed_range[0], float(rpm.min())),
                             max(self._speed_range[1], float(rpm.max()))]
        self.speed.extend(t, rpm[:, None])

    def on_vibration(self, block):
        """Feed one VibrationBlock to the health check and the order tracker."""
        self.problems.health.check_block(block)
        self.problems.update(block, block.stamp_ns + block.duration_ns)
        if tuple(block.channels) != self.channels:
            self.channels = tuple(dict.fromkeys(self.channels + tuple(block.channels)))
            if self.store is None:
                self.store = OrderTrackStore(self.orders, self.channels, self.speed_bins)
                self.order_map = OrderSpectrumStore(self.channels, self.map_bins)
        tracked = self.tracker.on_vibration(block)
        if tracked.points:
            valid = None if not self.problems.by_channel else np.array(
                [self.problems.valid(point, self.tracker.channels) for point in tracked.points])
            self.store.add_points(tracked.points, self.tracker.channels, valid)
        for spectrum in tracked.spectra:
            self.order_map.add(spectrum, self.tracker.channels)

    def part(self):
        """Return the OrderPart found so far."""
        self._flush_speed()
        return OrderPart(self.store or OrderTrackStore(self.orders, (), self.speed_bins),
                         self.order_map, self.speed_bins, self.time_at_speed, self.speed,
                         tuple(self._speed_range) if self._speed_seen else (0.0, 0.0),
                         dict(self.tracker.counters))


class _AlarmReplay:
    """
    The alarm side of a replay: the live comparator core, coverage, cascade, levels, .rrd.

    Fed every record in recording order with the node's clock ticks at bag
    time, so its alarm history is the live node's.
    """

    def __init__(self, prediction, settings):
        self.settings = settings
        self.prediction = prediction
        # The live node's core. Its time-domain order amplitudes feed no alarm, only the
        # dashboard: computed only for the .rrd (the report tracks orders in the angle domain).
        self.comparator = Comparator(replace(
            settings.comparator,
            order_tracks=settings.comparator.order_tracks and bool(settings.rerun_path)))
        self.events = []
        self.events_dropped = 0
        self._collect(self.comparator.on_prediction(prediction))
        campbell = prediction.campbell
        top_rpm = _top_rpm(prediction)
        self.max_rpm = settings.max_speed_factor * top_rpm
        max_hz = settings.cascade_max_hz or 1.3 * max(
            [float(np.max(m.frequency_hz)) for m in campbell.modes] +
            [max(_replay_orders(prediction, settings)) * top_rpm / 60.0])
        self.cascade = Cascade(np.linspace(0.0, 1.25 * top_rpm, settings.cascade_bins + 1),
                               peak_edges_hz=np.linspace(0.0, max_hz, 201),
                               peaks=np.zeros((settings.cascade_bins, 200), np.int64))
        self.coverage = Coverage(stream_gaps=Intervals(), speed_gaps=Intervals())
        self.problems = SensorProblems(self.comparator.health,
                                       settings.order_tracking.revolutions)
        self.coverage.sensor_problems = self.problems.by_channel
        self.channels = ()
        self._column = {}
        self.overall = None
        self.next_tick_ns = None
        self.ticks_skipped = 0
        self.tick_ns = int(settings.tick_period_s * NS)
        self._stale_ns = settings.comparator.critical.stale_timeout_s * NS
        self._next_block_ns = None
        self._last_speed_ns = None
        self.view = None
        self._rerun_speed_ns = None
        self._rerun_output_ns = None
        self._rerun_blocks = []

    def _collect(self, out):
        """Keep the alarm events of one comparator output."""
        if not out.events:
            return out
        room = MAX_EVENTS - len(self.events)
        self.events.extend(out.events[:max(room, 0)])
        self.events_dropped += max(0, len(out.events) - max(room, 0))
        return out

    def _mark(self, stamp_ns):
        """Keep the first/last time of any item."""
        c = self.coverage
        c.first_ns = stamp_ns if c.first_ns is None else min(c.first_ns, stamp_ns)
        c.last_ns = stamp_ns if c.last_ns is None else max(c.last_ns, stamp_ns)

    def on_time(self, time_ns):
        """Run the node's clock ticks (every tick_period_s of bag time) up to ``time_ns``."""
        if self.next_tick_ns is None:
            self.next_tick_ns = (time_ns // self.tick_ns + 1) * self.tick_ns
        # A long silence: the ticks of its first MAX_TICK_CATCHUP_S (timeouts, STALE) run,
        # the rest is skipped (bounded work whatever the next time stamp).
        skip_from = self.next_tick_ns + int(max(MAX_TICK_CATCHUP_S * NS, 10 * self._stale_ns))
        if time_ns > skip_from:
            while self.next_tick_ns <= skip_from:
                self._collect(self.comparator.tick(self.next_tick_ns))
                self.next_tick_ns += self.tick_ns
            self.next_tick_ns = time_ns // self.tick_ns * self.tick_ns
            self.ticks_skipped += 1
        while self.next_tick_ns <= time_ns:
            self._collect(self.comparator.tick(self.next_tick_ns))
            self.next_tick_ns += self.tick_ns

    def on_speed(self, sample):
        """Feed one SpeedSample to the comparator and the coverage."""
        self._mark(sample.stamp_ns)
        c = self.coverage
        c.speed_samples += 1
        c.speed_first_ns = sample.stamp_ns if c.speed_first_ns is None else c.speed_first_ns
        if self._last_speed_ns is not None and sample.stamp_ns - self._last_speed_ns > \
                self._stale_ns:
            c.speed_gaps.add(self._last_speed_ns, sample.stamp_ns)
        out = self._collect(self.comparator.on_speed(sample))
        if math.isfinite(_reference_rpm(sample, self.settings.comparator.reference_shaft)):
            self._last_speed_ns = sample.stamp_ns
        c.speed_last_ns = sample.stamp_ns
        self._rerun(sample, out)

    def on_vibration(self, block):
        """Feed one VibrationBlock to the comparator, cascade, levels and coverage."""
        self._mark(block.stamp_ns)
        c = self.coverage
        c.blocks += 1
        end_ns = block.stamp_ns + block.duration_ns
        c.vibration_first_ns = block.stamp_ns if c.vibration_first_ns is None \
            else c.vibration_first_ns
        c.vibration_last_ns = end_ns
        tolerance = 1.5 * NS / block.sample_rate_hz
        if self._next_block_ns is not None and block.stamp_ns - self._next_block_ns > tolerance:
            c.stream_gaps.add(self._next_block_ns, block.stamp_ns)
        self._next_block_ns = end_ns
        for name in block.channels:
            c.channel_time_ns[name] = c.channel_time_ns.get(name, 0) + block.duration_ns
        out = self._collect(self.comparator.on_vibration(block))
        self.problems.update(block, end_ns)
        if tuple(block.channels) != self.channels:
            self.channels = tuple(dict.fromkeys(self.channels + tuple(block.channels)))
            self._column = {name: i for i, name in enumerate(self.channels)}
            if self.overall is None:
                self.overall = DecimatedSeries(len(self.channels))
            # A channel renamed (or added) mid-bag: a new column, the rows so far are kept.
            self.overall.widen(len(self.channels))
        for frame, overall in zip(out.spectra, out.overall):
            rpm = overall[0].speed_rpm if overall else math.nan
            row = np.full(len(self.channels), math.nan)
            row[[self._column[o.sensor] for o in overall]] = [o.velocity_rms_mm_s for o in overall]
            self.overall.append(frame.stamp_ns, row)
            if math.isfinite(rpm):
                self.cascade.add(frame, rpm, out.channels)
        for peaks in out.peaks:
            self.cascade.add_peaks(peaks.speed_rpm, peaks.freqs_hz)
        self._rerun(block, out)

    # -- Rerun ------------------------------------------------------------
    def open_rerun(self, path):
        """Log the dashboard to an .rrd file with the live node's RerunView."""
        from rotor_monitor.views.rerun_view import RerunSinks, RerunView
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        # Logged in this thread: offline nothing must be dropped, nothing needs a queue.
        self.view = RerunView(RerunSinks(save_path=str(path)), recording_id='replay',
                              start=False, waterfall_period_s=RERUN_WATERFALL_S,
                              column_rows=RERUN_COLUMN_ROWS)
        self.view.log_now(self.prediction)

    def _rerun(self, record, out):
        """
        Feed the dashboard: every block's signal, speed 5 times a second, all alarms.

        Spectra with their levels and orders every RERUN_SPECTRUM_S of bag
        time, the waterfalls every RERUN_WATERFALL_S: the .rrd is a dashboard
        of the run (the report has every segment), not huge for a long bag.
        """
        if self.view is None:
            return
        stamp = record.stamp_ns
        if isinstance(record, SpeedSample):
            if self._rerun_speed_ns is None or stamp >= self._rerun_speed_ns:
                self._rerun_speed_ns = stamp + NS // 5
                self.view.log_now(record)
        else:
            self._rerun_signal(record)
        due = bool(out.spectra) and (self._rerun_output_ns is None or
                                     stamp >= self._rerun_output_ns)
        if due:
            self._rerun_output_ns = stamp + int(RERUN_SPECTRUM_S * NS)
        if out.events or due:
            self.view.log_now(out)

    def _rerun_signal(self, block=None):
        """
        Log the time signal of contiguous blocks ~RERUN_SPECTRUM_S at a time (None: the rest).

        One log call per channel for several blocks: the calls, not the
        samples, are what the .rrd costs.
        """
        pending = self._rerun_blocks
        if pending and (block is None or block.channels != pending[0].channels or
                        block.sample_rate_hz != pending[0].sample_rate_hz or
                        block.stamp_ns != pending[-1].stamp_ns + pending[-1].duration_ns or
                        block.stamp_ns - pending[0].stamp_ns >= RERUN_SPECTRUM_S * NS):
            first = pending[0]
            self.view.log_now(VibrationBlock(first.stamp_ns, first.sample_rate_hz, first.channels,
                                             np.concatenate([b.samples for b in pending])))
            pending.clear()
        if block is not None:
            pending.append(block)

    def close_rerun(self):
        """Log what is pending, flush and close the .rrd."""
        if self.view is not None:
            self._rerun_signal()
            self.view.close(timeout_s=60.0)

    def result(self, orders, provenance, counters, wall_s):
        """Identify resonances in the OrderPart ``orders``, pair them, return the ReplayResult."""
        resonances = identify(orders.store, self.settings.resonance)
        campbell = self.prediction.campbell
        result = ReplayResult(
            self.prediction, resonances, [], [], self.events, self.comparator.statuses(),
            orders.store, orders.order_map, self.cascade, orders.speed,
            self.overall or DecimatedSeries(0), self.channels, orders.speed_bins,
            orders.time_at_speed_s, self.coverage, provenance, counters,
            orders.speed_range_rpm, wall_s)
        result.comparisons, result.unpaired = compare(
            resonances, self.prediction.critical_speeds, campbell.operating_range_rpm,
            orders.speed_range_rpm, self.settings.resonance, result.time_between)
        return result


def _pump(bag, codec, settings, gate, on_speed, on_vibration, on_time=None):
    """
    Return (IngestPump over a BagSource of ``bag``, list that receives the source).

    The records and recording times reach the callbacks through the _InputGate ``gate``.
    """
    box = []
    on_speed, on_vibration, on_time = _gate(gate, on_speed, on_vibration, on_time)

    def open_source():
        box.append(sources.open_source('auto', str(bag), rate=0.0,
                                       speed_topic=settings.speed_topic,
                                       vibration_topic=settings.vibration_topic))
        return box[-1]

    return IngestPump(open_source, BlockAssembler(codec), on_speed, on_vibration,
                      on_time=on_time), box


def _track_orders(bag, codec, settings, orders):
    """Read ``bag`` into the _OrderReplay ``orders``; return its OrderPart."""
    pump, _ = _pump(bag, codec, settings, _InputGate(settings, orders.max_rpm), orders.on_speed,
                    orders.on_vibration)
    while pump.step(timeout=0.0, batch=1024):
        pass
    return orders.part()


def _order_worker(conn, bag, codec, settings, orders, parent_pid):
    """Second process: :func:`_track_orders`, the OrderPart sent back through ``conn``."""
    # Ctrl-C is the parent's to handle (it stops this process): no second traceback here.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _end_with_parent(parent_pid)
    try:
        conn.send(('ok', _track_orders(bag, codec, settings, orders)))
    except Exception as err:  # noqa: B902 - any failure goes back to the parent as text
        conn.send(('error', f'{type(err).__name__}: {err}'))
    finally:
        conn.close()


def _end_with_parent(parent_pid):
    """Have the kernel SIGTERM this process when its parent dies (Linux; elsewhere nothing)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG: no orphan blocked on a pipe write
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)


class _OrderProcess:
    """Run the order-tracking side in a forked process reading the bag alongside."""

    def __init__(self, bag, codec, settings, orders):
        context = multiprocessing.get_context('fork')
        self._conn, child = context.Pipe(duplex=False)
        self._process = context.Process(target=_order_worker, name='replay-orders',
                                        args=(child, bag, codec, settings, orders, os.getpid()),
                                        daemon=True)
        self._process.start()
        child.close()

    def part(self):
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

    def close(self):
        """Stop the process if it still runs (the replay failed)."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._conn.close()


def _fan_out(*calls):
    """Return one callback calling every one of ``calls`` with the same record."""
    def call(record):
        for each in calls:
            each(record)
    return call


def replay(bag, rig_config, settings=ReplaySettings()):
    """
    Replay ``bag`` against the prediction of ``rig_config``; return a ReplayResult.

    ``bag`` a rosbag2 directory or its .db3 / .mcap file; ``rig_config`` a
    rig YAML path (or dict / RigConfig). A damaged bag is processed up to
    the damage (``coverage.damaged`` says where); a missing bag, or one
    that gives no data at all, raises RotorModelError. With
    ``settings.parallel`` (and where processes can fork) the order tracking
    runs in a second process that reads the bag itself; the results are the
    same as in one process.
    """
    start = time.perf_counter()
    if not Path(bag).exists():
        raise RotorModelError(f'bag {bag}: no such file or directory')
    rig = rig_config if hasattr(rig_config, 'analysis_orders') else load_config(rig_config)
    codec, dbc = _codec(settings, rig)
    # A recording with nothing usable fails in one line before the prediction is computed.
    probe_recording(_pump(bag, codec, settings, _InputGate(settings, math.inf), None, None)[0])
    prediction = as_received(compute_prediction(rig, n_modes=settings.n_modes))
    provenance = bag_provenance(bag)
    provenance['dbc'] = {'path': str(dbc), 'sha256': sha256_of(dbc)}
    if isinstance(rig_config, (str, Path)):
        provenance['config'] = {'path': str(rig_config), 'bytes': Path(rig_config).stat().st_size,
                                'sha256': sha256_of(rig_config)}
    provenance['rig'] = rig.rig
    alarms = _AlarmReplay(prediction, settings)
    orders = _OrderReplay(prediction, settings)
    order_error = ''
    # Forked before any thread starts here (progress bar, Rerun).
    worker = None
    if settings.parallel and 'fork' in multiprocessing.get_all_start_methods():
        try:
            worker = _OrderProcess(bag, codec, settings, orders)
        except OSError as err:  # no process to be had (limits): one process, same result
            order_error = f'replay order tracking process not started: {err}'
    gate = _InputGate(settings, alarms.max_rpm)
    try:
        if worker is None:
            pump, source_box = _pump(bag, codec, settings, gate,
                                     _fan_out(alarms.on_speed, orders.on_speed),
                                     _fan_out(alarms.on_vibration, orders.on_vibration),
                                     alarms.on_time)
        else:
            pump, source_box = _pump(bag, codec, settings, gate, alarms.on_speed,
                                     alarms.on_vibration, alarms.on_time)
        if settings.rerun_path:
            alarms.open_rerun(settings.rerun_path)
        _run_with_progress(pump, alarms.coverage, provenance, bag, settings.progress)
        if alarms.coverage.last_ns is not None:
            alarms.on_time(alarms.coverage.last_ns)
        if pump.state == FAILED:
            if alarms.coverage.first_ns is None:
                raise RotorModelError(pump.error)
            alarms.coverage.damaged = pump.error
        if worker is None:
            part = orders.part()
        else:
            try:
                part = worker.part()
            except RotorModelError as err:
                # Nothing is lost to a failed helper: the order tracking reads the bag again here.
                print(f'replay: {err}; tracking the orders in this process instead',
                      file=sys.stderr)
                order_error = str(err)
                part = _track_orders(bag, codec, settings, _OrderReplay(prediction, settings))
    finally:
        # The helper first: an interrupted run must not leave it blocked on its pipe.
        if worker is not None:
            worker.close()
        alarms.close_rerun()
    source = source_box[-1] if source_box else None
    comparator = alarms.comparator
    counters = {'ingest': pump.counters.as_dict(),
                'source_faults': dict(source.faults) if source else {},
                'source': source.report() if source else {},
                'order_tracking': part.counters,
                'comparator_blocks': comparator.blocks_processed,
                'comparator_samples': comparator.samples_processed,
                'events_dropped': alarms.events_dropped,
                'stale_at_end': [s.source for s in comparator.statuses() if s.level == STALE],
                'rerun_dropped': alarms.view.dropped if alarms.view else 0,
                'processes': 1 if worker is None else 2,
                'order_process_error': order_error,
                'rejected': gate.totals(),
                'tick_gaps_skipped': alarms.ticks_skipped}
    # The report compares with criticals at every speed the run reached, above the grid too.
    alarms.prediction = prediction_covering(prediction, rig, part.speed_range_rpm,
                                            settings.n_modes)
    return alarms.result(part, provenance, counters, time.perf_counter() - start)


def _raise_interrupt(signum, frame):
    """SIGTERM handler: stop like Ctrl-C (the finally blocks clean up)."""
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _move_report(stage, outdir):
    """
    Put the finished report folder ``stage`` in the place of ``outdir``.

    A missing ``outdir`` is one rename. A previous report (only REPORT_FILES)
    is renamed aside, the new one renamed in, the old one deleted. A folder
    holding other files keeps them: each report file is renamed over its
    old version and a report file this run did not write is removed (no old
    report.html beside a new summary.json).
    """
    if not outdir.exists():
        os.rename(stage, outdir)
        return
    if {p.name for p in outdir.iterdir()} <= set(REPORT_FILES):
        old = Path(tempfile.mkdtemp(prefix=f'.{outdir.name}.old-', dir=outdir.parent))
        os.rename(outdir, old / outdir.name)
        os.rename(stage, outdir)
        shutil.rmtree(old, ignore_errors=True)
        return
    for name in REPORT_FILES:
        if (stage / name).exists():
            os.replace(stage / name, outdir / name)
        elif (outdir / name).exists():
            (outdir / name).unlink()
    shutil.rmtree(stage, ignore_errors=True)


@contextmanager
def staged_report(outdir):
    """
    Yield a temporary sibling folder to write a report in; it becomes ``outdir`` at the end.

    A block that fails or is interrupted (Ctrl-C, or SIGTERM, turned into
    KeyboardInterrupt while the block runs) leaves ``outdir`` as it was and
    no partial file (not even a partial replay.rrd); what was (not) written
    is said on stderr.
    """
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise RotorModelError(f'--report {outdir}: exists and is not a directory')
    outdir.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f'.{outdir.name}.partial-', dir=outdir.parent))
    previous = None
    if threading.current_thread() is threading.main_thread():  # only it may set handlers
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield stage
        _move_report(stage, outdir)
    except BaseException as err:
        shutil.rmtree(stage, ignore_errors=True)
        kept = f'the previous report in {outdir} is untouched' if outdir.exists() else \
            f'{outdir} was not created'
        # A refused input is already one line from the CLI (exit 2); say more only when
        # the run was interrupted or broke.
        if not isinstance(err, RotorModelError):
            what = 'interrupted' if isinstance(err, KeyboardInterrupt) else 'failed'
            print(f'rotor-monitor replay: {what}; no report written, {kept}', file=sys.stderr)
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run_with_progress(pump, coverage, provenance, bag, progress):
    """Run ``pump`` to its end with a tqdm bar of bag seconds on stderr."""
    span_ns = None
    if provenance['start_ns'] is not None:
        span_ns = max(provenance['end_ns'] - provenance['start_ns'], 1)
    bar = tqdm(total=round(span_ns / NS, 1) if span_ns else None, unit='s bag',
               file=sys.stderr, disable=not progress, desc=Path(bag).name,
               bar_format='{l_bar}{bar}| {n:.1f}/{total_fmt} s [{elapsed}<{remaining}]')
    shown = 0.0
    try:
        while pump.step(timeout=0.0, batch=256):
            if coverage.last_ns is not None and coverage.first_ns is not None:
                origin = provenance['start_ns'] or coverage.first_ns
                now = round((coverage.last_ns - origin) / NS, 1)
                if now > shown:
                    bar.update(now - shown)
                    shown = now
    finally:
        bar.close()
