"""
The alarm side of a replay: the live comparator core, coverage, cascade, levels, .rrd.

:class:`AlarmReplay` is fed every record in recording order with the
comparator node's clock ticks at bag time, so its alarm history is the
live node's; beside it, it keeps what the bag held and what was missing
(:class:`~rotor_monitor.offline.series.Coverage`), the cascade of spectra
against speed, the overall levels and, optionally, the dashboard .rrd.
"""
from dataclasses import replace
from functools import partial
import logging
import math
from pathlib import Path
from typing import Any, Optional

import numpy as np
from rotor_model.errors import RotorModelError
from rotor_model.units import NS
from rotor_monitor.analysis.comparator import Comparator, ComparatorOutput
from rotor_monitor.analysis.resonance import identify
from rotor_monitor.analysis.resonance_pairing import compare
from rotor_monitor.offline.dashboard_process import open_dashboard
from rotor_monitor.offline.gate import reference_rpm
from rotor_monitor.offline.order_replay import OrderPart
from rotor_monitor.offline.result import ReplayResult, time_in_band
from rotor_monitor.offline.sensor_problems import SensorProblems
from rotor_monitor.offline.series import Cascade, Coverage, DecimatedSeries
from rotor_monitor.offline.settings import ReplaySettings, top_rpm, tracked_orders
from rotor_monitor.records import AlarmEvent, Prediction, SpeedSample, VibrationBlock
from rotor_monitor.views.dashboard_feed import DECIMATE_HZ, DecimatedSignal, signal_decimation

log = logging.getLogger(__name__)

MAX_EVENTS = 20000
# Clock ticks run over a silence in the recording at most this long (s); the rest of a longer
# silence is skipped: with no data every source is STALE after the stale timeout anyway.
MAX_TICK_CATCHUP_S = 600.0
# Bag time (s) between two spectra (with levels, orders) and two waterfall images in replay.rrd.
RERUN_SPECTRUM_S = 2.0
RERUN_WATERFALL_S = 10.0
# Rows of a time series sent to replay.rrd in one send_columns call (not one log per sample).
RERUN_COLUMN_ROWS = 4096
# Bag time (s) of contiguous signal sent to replay.rrd in one send_columns call per channel.
RERUN_SIGNAL_S = 20.0
# The comparator's output for a speed sample of a run it took whole: nothing (never changed).
_NOTHING = ComparatorOutput()


class _Dashboard:
    """
    What of a replay goes to its .rrd, and when: a dashboard of the run, not every segment.

    Every block's signal (contiguous blocks up to RERUN_SIGNAL_S at a time),
    the speed 5 times a second, all alarms; spectra with their levels and
    orders every RERUN_SPECTRUM_S of bag time, the waterfalls every
    RERUN_WATERFALL_S: the report has every segment, the .rrd stays small.
    ``parallel`` the .rrd is written by a forked process
    (:mod:`~rotor_monitor.offline.dashboard_process`), the same file.
    """

    def __init__(self, path: str, prediction: Prediction, parallel: bool = False):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        # Every record logged as given, no queue: offline nothing must be dropped.
        self.view = open_dashboard(str(path), prediction, {
            'recording_id': 'replay', 'waterfall_period_s': RERUN_WATERFALL_S,
            'column_rows': RERUN_COLUMN_ROWS, 'decimate_hz': DECIMATE_HZ}, parallel)
        self._speed_due_ns: Optional[int] = None
        self._output_due_ns: Optional[int] = None
        # The pending contiguous blocks: the first, the last, their decimated samples.
        self._first: Optional[VibrationBlock] = None
        self._last: Optional[VibrationBlock] = None
        self._decimated: list[np.ndarray] = []
        self._pending_samples = 0

    def add(self, record: SpeedSample | VibrationBlock, out: ComparatorOutput) -> None:
        """Log what is due of one record and the comparator's output for it."""
        stamp = record.stamp_ns
        if isinstance(record, SpeedSample):
            if self._speed_due_ns is None or stamp >= self._speed_due_ns:
                self._speed_due_ns = stamp + NS // 5
                self.view.log_now(record)
        else:
            self._signal(record)
        due = self._spectra_due(stamp, out)
        if due:
            self._output_due_ns = stamp + int(RERUN_SPECTRUM_S * NS)
        if out.events or due:
            self.view.log_now(out)

    def shows(self, stamp_ns: int, out: ComparatorOutput) -> bool:
        """Whether :meth:`add` logs ``out``, the output for a record stamped ``stamp_ns``."""
        return bool(out.events) or self._spectra_due(stamp_ns, out)

    def _spectra_due(self, stamp_ns: int, out: ComparatorOutput) -> bool:
        """Whether the spectra of ``out`` are due (RERUN_SPECTRUM_S after the last logged)."""
        return bool(out.spectra) and (self._output_due_ns is None or
                                      stamp_ns >= self._output_due_ns)

    def _signal(self, block: Optional[VibrationBlock]) -> None:
        """
        Log the time signal of the pending contiguous blocks when ``block`` does not continue them.

        One log call per channel for several blocks: the calls, not the
        samples, are what the .rrd costs. Each block is decimated as it
        comes, at the phase of the joined blocks (what the view would keep
        of them joined), so only the samples logged are copied and sent.
        None logs the rest.
        """
        first, last = self._first, self._last
        if first is not None and last is not None and (
                block is None or block.channels != first.channels or
                block.sample_rate_hz != first.sample_rate_hz or
                block.stamp_ns != last.stamp_ns + last.duration_ns or
                block.stamp_ns - first.stamp_ns >= RERUN_SIGNAL_S * NS):
            _, period_ns = signal_decimation(first.sample_rate_hz, DECIMATE_HZ)
            self.view.log_now(DecimatedSignal(first.stamp_ns, period_ns, first.channels,
                                              np.concatenate(self._decimated)))
            self._first = None
            self._decimated.clear()
            self._pending_samples = 0
        if block is not None:
            step, _ = signal_decimation(block.sample_rate_hz, DECIMATE_HZ)
            self._decimated.append(block.samples[-self._pending_samples % step::step])
            self._pending_samples += block.samples.shape[0]
            if self._first is None:
                self._first = block
            self._last = block

    def close(self) -> int:
        """Log what is pending, flush and close the .rrd; return the records it dropped."""
        self._signal(None)
        self.view.close(timeout_s=60.0)
        return self.view.dropped


class AlarmReplay:
    """
    The live comparator core over a recording, with coverage, cascade, levels and .rrd.

    ``events`` the first MAX_EVENTS AlarmEvents (``events_dropped`` the
    rest); ``ticks_skipped`` silences longer than MAX_TICK_CATCHUP_S whose
    ticks were skipped; ``rerun_dropped`` records the .rrd dropped;
    ``rerun_error`` why the .rrd was not written ('' when it was).
    """

    def __init__(self, prediction: Prediction, settings: ReplaySettings):
        """Compare with ``prediction`` as the comparator node configured by ``settings``."""
        self.settings = settings
        # The live node's core. Its time-domain order amplitudes feed no alarm, only the
        # dashboard, which shows those of one segment now and then: asked for those only,
        # and only for the .rrd (the report tracks orders in the angle domain).
        self.comparator = Comparator(replace(settings.comparator, order_tracks=False))
        self._order_tracks = settings.comparator.order_tracks and bool(settings.rerun_path)
        self.events: list[AlarmEvent] = []
        self.events_dropped = 0
        self._collect(self.comparator.on_prediction(prediction))
        top = top_rpm(prediction)
        self.max_rpm = settings.max_speed_factor * top
        max_hz = settings.cascade_max_hz or 1.3 * max(
            [float(np.max(m.frequency_hz)) for m in prediction.campbell.modes] +
            [max(tracked_orders(prediction, settings)) * top / 60.0])
        self.cascade = Cascade.over(1.25 * top, settings.cascade_bins, max_hz)
        self.problems = SensorProblems(self.comparator.health,
                                       settings.order_tracking.revolutions)
        self.coverage = Coverage(sensor_problems=self.problems.by_channel)
        self.channels: tuple[str, ...] = ()
        self._column: dict[str, int] = {}
        self.overall = DecimatedSeries(0)
        self.next_tick_ns: Optional[int] = None
        self.ticks_skipped = 0
        self.tick_ns = int(settings.tick_period_s * NS)
        self._stale_ns = settings.comparator.critical.stale_timeout_s * NS
        self._next_block_ns: Optional[int] = None
        self._last_speed_ns: Optional[int] = None
        self.rerun_dropped = 0
        self.rerun_error = ''
        self._rerun_path = settings.rerun_path
        self._dashboard = _Dashboard(settings.rerun_path, prediction, settings.parallel) \
            if settings.rerun_path else None

    def _collect(self, out: ComparatorOutput) -> ComparatorOutput:
        """Keep the alarm events of one comparator output."""
        if not out.events:
            return out
        room = max(MAX_EVENTS - len(self.events), 0)
        self.events.extend(out.events[:room])
        self.events_dropped += max(0, len(out.events) - room)
        return out

    def on_time(self, time_ns: int) -> None:
        """Run the node's clock ticks (every tick_period_s of bag time) up to ``time_ns``."""
        if self.next_tick_ns is not None and time_ns < self.next_tick_ns:
            return  # no tick due (most records)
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

    def on_speed(self, sample: SpeedSample) -> None:
        """Feed one SpeedSample to the comparator and the coverage."""
        stamp_ns, c = sample.stamp_ns, self.coverage
        c.mark(stamp_ns)
        c.speed_samples += 1
        if c.speed_first_ns is None:
            c.speed_first_ns = stamp_ns
        last_ns = self._last_speed_ns
        if last_ns is not None and stamp_ns - last_ns > self._stale_ns:
            c.speed_gaps.add(last_ns, stamp_ns)
        out = self.comparator.on_speed(sample)
        if out.events:
            self._collect(out)
        if math.isfinite(reference_rpm(sample, self.settings.comparator.reference_shaft)):
            self._last_speed_ns = stamp_ns
        c.speed_last_ns = stamp_ns
        if self._dashboard is not None:
            self._dashboard.add(sample, out)

    def on_speeds(self, times_ns: list[int], samples: list[SpeedSample]) -> None:
        """
        Feed SpeedSamples with their recording times, as on_time and on_speed for each would.

        The samples between two clock ticks go to the comparator as runs
        (:meth:`Comparator.on_speed_run`) as far as it takes them so, the
        sample after a run one by one; once it takes none, the rest one by one.
        """
        n, i = len(samples), 0
        while i < n:
            self.on_time(times_ns[i])
            next_tick_ns = self.next_tick_ns
            end = i + 1
            while end < n and next_tick_ns is not None and times_ns[end] < next_tick_ns:
                end += 1
            # Their times are before the next tick: no on_time until ``end``.
            while i < end:
                taken = self.comparator.on_speed_run(samples[i:end]) if end - i > 1 else 0
                if taken:
                    self._took(samples[i:i + taken])
                    i += taken
                    if i < end:
                        self.on_speed(samples[i])
                        i += 1
                else:
                    for sample in samples[i:end]:
                        self.on_speed(sample)
                    i = end

    def _took(self, samples: list[SpeedSample]) -> None:
        """Add a run the comparator took to the coverage and .rrd, as on_speed for each would."""
        c = self.coverage
        stamps = [s.stamp_ns for s in samples]
        c.mark(stamps[0])
        c.mark(stamps[-1])
        c.speed_samples += len(stamps)
        if c.speed_first_ns is None:
            c.speed_first_ns = stamps[0]
        # A run the comparator took has finite reference speeds only.
        last_ns = self._last_speed_ns
        for stamp_ns in stamps:
            if last_ns is not None and stamp_ns - last_ns > self._stale_ns:
                c.speed_gaps.add(last_ns, stamp_ns)
            last_ns = stamp_ns
        self._last_speed_ns = c.speed_last_ns = last_ns
        if self._dashboard is not None:
            for sample in samples:
                self._dashboard.add(sample, _NOTHING)

    def _add_channels(self, channels: tuple[str, ...]) -> None:
        """
        Take in a block's channel names: new ones become new columns of the overall levels.

        The one place ``channels`` and its column index change (a channel
        renamed or added mid-bag: a new column, the rows so far are kept).
        """
        self.channels = tuple(dict.fromkeys(self.channels + channels))
        self._column = {name: i for i, name in enumerate(self.channels)}
        self.overall.widen(len(self.channels))

    def on_vibration(self, block: VibrationBlock) -> None:
        """Feed one VibrationBlock to the comparator, cascade, levels and coverage."""
        c = self.coverage
        c.mark(block.stamp_ns)
        c.blocks += 1
        duration_ns = block.duration_ns
        end_ns = block.stamp_ns + duration_ns
        if c.vibration_first_ns is None:
            c.vibration_first_ns = block.stamp_ns
        c.vibration_last_ns = end_ns
        tolerance = 1.5 * NS / block.sample_rate_hz
        if self._next_block_ns is not None and block.stamp_ns - self._next_block_ns > tolerance:
            c.stream_gaps.add(self._next_block_ns, block.stamp_ns)
        self._next_block_ns = end_ns
        for name in block.channels:
            c.channel_time_ns[name] = c.channel_time_ns.get(name, 0) + duration_ns
        out = self._collect(self.comparator.on_vibration(block))
        self.problems.update(block, end_ns)
        if tuple(block.channels) != self.channels:
            self._add_channels(tuple(block.channels))
        for frame, overall in zip(out.spectra, out.overall):
            rpm = overall[0].speed_rpm if overall else math.nan
            levels = [o.velocity_rms_mm_s for o in overall]
            if out.channels == self.channels:  # the usual block: a level for every column
                self.overall.append(frame.stamp_ns, levels)
            else:
                row = np.full(len(self.channels), math.nan)
                row[[self._column[o.sensor] for o in overall]] = levels
                self.overall.append(frame.stamp_ns, row)
            if math.isfinite(rpm):
                self.cascade.add(frame, rpm, out.channels)
        for peaks in out.peaks:
            self.cascade.add_peaks(peaks.speed_rpm, peaks.freqs_hz)
        if self._dashboard is not None:
            if self._order_tracks and self._dashboard.shows(block.stamp_ns, out):
                self._add_order_track(out, block.sample_rate_hz)
            self._dashboard.add(block, out)

    def _add_order_track(self, out: ComparatorOutput, sample_rate_hz: float) -> None:
        """
        Add to ``out`` the order tracks of its last segment with a speed, the ones shown.

        The dashboard logs the last OrderFrame of the outputs it shows; the
        live node's order tracks of every segment would be computed for
        nothing.
        """
        for frame in reversed(out.spectra):
            track = self.comparator.order_frame(frame, sample_rate_hz)
            if track is not None:
                out.orders.append(track)
                return

    def close(self) -> None:
        """
        Finish the .rrd, if any (log what is pending, flush, close).

        A .rrd whose writer failed (the dashboard process died) is removed and
        ``rerun_error`` says why: the replay and its report do not need it, and
        a partial file would look like the whole run.
        """
        dashboard, self._dashboard = self._dashboard, None
        if dashboard is None:
            return
        try:
            self.rerun_dropped = dashboard.close()
        except RotorModelError as err:
            self.rerun_error = str(err)
            Path(self._rerun_path).unlink(missing_ok=True)
            log.error('%s; %s removed, the replay goes on without it', err, self._rerun_path)

    def result(self, *, prediction: Prediction, orders: OrderPart, provenance: dict[str, Any],
               counters: dict[str, Any], wall_s: float) -> ReplayResult:
        """
        Identify resonances in the OrderPart ``orders``, pair them with ``prediction``.

        ``prediction`` the one to compare with (covering the speeds the run
        reached); returns the ReplayResult.
        """
        resonances = identify(orders.store, self.settings.resonance)
        comparisons, unpaired = compare(
            resonances, prediction.critical_speeds, prediction.campbell.operating_range_rpm,
            orders.speed_range_rpm, self.settings.resonance,
            partial(time_in_band, orders.speed_bins, orders.time_at_speed_s))
        return ReplayResult(
            prediction=prediction, resonances=resonances, comparisons=comparisons,
            unpaired=unpaired, events=self.events, statuses=self.comparator.statuses(),
            store=orders.store, order_map=orders.order_map, cascade=self.cascade,
            speed=orders.speed, overall=self.overall, channels=self.channels,
            speed_bins=orders.speed_bins, time_at_speed_s=orders.time_at_speed_s,
            coverage=self.coverage, provenance=provenance, counters=counters,
            measured_range_rpm=orders.speed_range_rpm, wall_s=wall_s)
