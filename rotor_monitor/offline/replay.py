"""
Offline replay of a recorded test against the predictions (no ROS graph).

:func:`replay` reads a bag (``.db3`` / ``.mcap``, our ``speed`` /
``vibration`` topics or raw ros2_socketcan frames decoded through the DBC)
or a CAN log through the ingest's own
:class:`~rotor_monitor.ingest.pump.IngestPump`,
:class:`~rotor_monitor.ingest.sources.BagSource` and
:class:`~rotor_monitor.ingest.block_assembler.BlockAssembler`, as fast as the
machine allows, and feeds every record to two sides:

* the alarm side (:mod:`rotor_monitor.offline.alarm_replay`): the live
  node's :class:`~rotor_monitor.analysis.comparator.Comparator` in
  recording order, with the node's 0.1 s clock ticks at bag time, and the
  prediction passed through the ``model/*`` message codecs as the node
  receives it: the alarm history is the one the live node would have
  raised; beside it the coverage (stream and speed gaps, sensor problems,
  a damaged end), the cascade of spectra against speed, the overall
  levels and the dashboard .rrd;
* the order-tracking side (:mod:`rotor_monitor.offline.order_replay`):
  order tracks and order spectra binned by speed, the time at each speed
  and the speed history, in a second process reading the recording
  alongside (``ReplaySettings.parallel``) or in this one.

Memory does not grow with the bag (:mod:`rotor_monitor.offline.series`). At
the end the measured resonances are identified and paired with the
predicted critical speeds (:mod:`rotor_monitor.analysis.resonance`) into a
:class:`~rotor_monitor.offline.result.ReplayResult`.

Input cannot commit unbounded work: an
:class:`~rotor_monitor.offline.gate.InputGate` in front of both sides
rejects, and counts per topic, records stamped far from the recording time
and reference speeds far above the prediction's speed grid; the clock ticks
over a long silence are bounded. :func:`staged_report` writes the report
folder atomically and turns SIGTERM into a clean stop like Ctrl-C.

What a user should see (the order process failing, a report not written)
is logged to ``logging.getLogger('rotor_monitor.offline...')``; the
``rotor-monitor replay`` command shows it on stderr.
"""
from collections.abc import Callable, Iterator
from contextlib import contextmanager
import logging
import math
import os
from pathlib import Path
import shutil
import signal
import sys
import tempfile
import threading
import time
from typing import Any, Optional

from rotor_model.config import load_config, RigConfig
from rotor_model.errors import RotorModelError
from rotor_model.units import NS
from rotor_monitor.analysis.prediction import as_received, compute_prediction
from rotor_monitor.analysis.prediction_cache import cached_prediction, rig_sha256
from rotor_monitor.analysis.resonance_pairing import prediction_covering
from rotor_monitor.ingest.can_codec import RigCodec
from rotor_monitor.ingest.pump import FAILED, IngestPump, probe_recording
from rotor_monitor.offline.alarm_replay import (
    AlarmReplay,
    RERUN_COLUMN_ROWS,
    RERUN_SPECTRUM_S,
    RERUN_WATERFALL_S,
)
from rotor_monitor.offline.forking import can_fork
from rotor_monitor.offline.gate import InputGate
from rotor_monitor.offline.order_replay import (
    OrderPart,
    OrderProcess,
    OrderReplay,
    track_orders,
)
from rotor_monitor.offline.provenance import bag_provenance, sha256_of
from rotor_monitor.offline.reading import recording_pump, RecordingOpener, rig_codec
from rotor_monitor.offline.result import ReplayResult
from rotor_monitor.offline.series import Cascade, Coverage, DecimatedSeries, Intervals
from rotor_monitor.offline.settings import ReplaySettings
from rotor_monitor.records import Prediction, STALE
from tqdm import tqdm

# The names importers know from this module (before it was split into its parts).
__all__ = [
    'bag_provenance', 'Cascade', 'Coverage', 'DecimatedSeries', 'Intervals', 'replay',
    'REPORT_FILES', 'ReplayResult', 'ReplaySettings', 'RERUN_COLUMN_ROWS', 'RERUN_SPECTRUM_S',
    'RERUN_WATERFALL_S', 'sha256_of', 'staged_report',
]

log = logging.getLogger(__name__)

# The files a replay writes into its report folder (the folder is replaced as a whole).
REPORT_FILES = ('report.html', 'summary.json', 'replay.rrd')
# Predictions kept by prediction_for: (rig config sha256, n_modes) -> Prediction.
PREDICTIONS_KEPT = 4
_PREDICTIONS: dict[tuple[str, int], Prediction] = {}


def prediction_for(rig: RigConfig, n_modes: int) -> Prediction:
    """
    Return the Prediction of ``rig`` (``n_modes`` modes) as the comparator node receives it.

    See :func:`kept_prediction`, which also says where it came from.
    """
    return kept_prediction(rig, n_modes)[0]


def kept_prediction(rig: RigConfig, n_modes: int) -> tuple[Prediction, dict[str, Any]]:
    """
    Return (the Prediction of ``rig`` with ``n_modes`` modes, received; where it came from).

    Solved once per rig content on a machine (a test cell replays many bags
    of one rig in fresh processes; the solve costs seconds): kept in this
    process by the sha256 of the config's JSON (at most PREDICTIONS_KEPT,
    the oldest dropped first), and on disk by
    :func:`~rotor_monitor.analysis.prediction_cache.cached_prediction`, so
    any change to the rig or to the model code is a new solve. The origin is
    ``{'source': 'memory' | 'cache' | 'solved', 'cpu_s': ...}``.
    """
    key = (rig_sha256(rig), int(n_modes))
    if key in _PREDICTIONS:
        return _PREDICTIONS[key], {'source': 'memory', 'cpu_s': 0.0}
    prediction, origin = cached_prediction(
        {'kind': 'replay', 'rig_sha256': key[0], 'n_modes': key[1]},
        lambda: as_received(compute_prediction(rig, n_modes=n_modes)))
    while len(_PREDICTIONS) >= PREDICTIONS_KEPT:
        _PREDICTIONS.pop(next(iter(_PREDICTIONS)))
    _PREDICTIONS[key] = prediction
    return prediction, origin


def _gate(settings: ReplaySettings, max_rpm: float) -> InputGate:
    """Return a fresh InputGate of ``settings``' comparator for speeds up to ``max_rpm``."""
    return InputGate(settings.comparator.stamps, settings.comparator.reference_shaft, max_rpm)


def _fan_out(*calls: Callable[[Any], None]) -> Callable[[Any], None]:
    """Return one callback calling every one of ``calls`` with the same record."""
    def call(record: Any) -> None:
        for each in calls:
            each(record)
    return call


def _provenance(bag: str | Path, rig_config: Any, rig: RigConfig, dbc: Path) -> dict:
    """Return the provenance of a replay: the bag's, the DBC's and the config's hashes, the rig."""
    provenance = bag_provenance(bag)
    provenance['dbc'] = {'path': str(dbc), 'sha256': sha256_of(dbc)}
    if isinstance(rig_config, (str, Path)):
        provenance['config'] = {'path': str(rig_config), 'bytes': Path(rig_config).stat().st_size,
                                'sha256': sha256_of(rig_config)}
    provenance['rig'] = rig.rig
    return provenance


def replay(bag: str | Path, rig_config: str | Path | dict | RigConfig,
           settings: ReplaySettings = ReplaySettings()) -> ReplayResult:
    """
    Replay ``bag`` against the prediction of ``rig_config``; return a ReplayResult.

    ``bag`` a rosbag2 directory or its .db3 / .mcap file, or a CAN log;
    ``rig_config`` a rig YAML path (or dict / RigConfig). A damaged bag is
    processed up to the damage (``coverage.damaged`` says where); a missing
    bag, or one that gives no data at all, raises RotorModelError. With
    ``settings.parallel`` (and where processes can fork) the order tracking
    runs in a second process that reads the bag itself; the results are the
    same as in one process, and a failed second process costs only time.
    """
    start = time.perf_counter()
    if not Path(bag).exists():
        raise RotorModelError(f'bag {bag}: no such file or directory')
    bag = str(bag)
    rig = rig_config if isinstance(rig_config, RigConfig) else load_config(rig_config)
    codec, dbc = rig_codec(settings, rig)
    # A recording with nothing usable fails in one line before the prediction is computed.
    probe_recording(recording_pump(RecordingOpener(bag, settings), codec,
                                   _gate(settings, math.inf), None, None))
    prediction, prediction_origin = kept_prediction(rig, settings.n_modes)
    provenance = _provenance(bag, rig_config, rig, dbc)
    orders = OrderReplay(prediction, settings)
    order_error = ''
    # Forked before any thread starts here (progress bar, Rerun).
    worker: Optional[OrderProcess] = None
    if settings.parallel and can_fork():
        try:
            worker = OrderProcess(bag, codec, settings, orders)
        except OSError as err:  # no process to be had (limits): one process, same result
            order_error = f'replay order tracking process not started: {err}'
    alarms: Optional[AlarmReplay] = None
    try:
        alarms = AlarmReplay(prediction, settings)  # opens the .rrd: after the fork
        gate = _gate(settings, alarms.max_rpm)
        opener = RecordingOpener(bag, settings)
        if worker is None:
            pump = recording_pump(opener, codec, gate,
                                  _fan_out(alarms.on_speed, orders.on_speed),
                                  _fan_out(alarms.on_vibration, orders.on_vibration),
                                  alarms.on_time)
        else:
            pump = recording_pump(opener, codec, gate, alarms.on_speed, alarms.on_vibration,
                                  alarms.on_time, alarms.on_speeds)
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
            part, order_error = _order_part(worker, bag, codec, settings, prediction)
    finally:
        # The helper first: an interrupted run must not leave it blocked on its pipe.
        if worker is not None:
            worker.close()
        if alarms is not None:
            alarms.close()
    counters = _counters(pump, opener, part, alarms, gate, worker is not None, order_error)
    counters['prediction'] = prediction_origin
    # The report compares with criticals at every speed the run reached, above the grid too.
    covering = prediction_covering(prediction, rig, part.speed_range_rpm, settings.n_modes)
    return alarms.result(prediction=covering, orders=part, provenance=provenance,
                         counters=counters, wall_s=time.perf_counter() - start)


def _order_part(worker: OrderProcess, bag: str, codec: RigCodec, settings: ReplaySettings,
                prediction: Prediction) -> tuple[OrderPart, str]:
    """Return (the second process's OrderPart, '') or, when it failed, (this one's, why)."""
    try:
        return worker.part(), ''
    except RotorModelError as err:
        # Nothing is lost to a failed helper: the order tracking reads the bag again here.
        log.warning('%s; tracking the orders in this process instead', err)
        return track_orders(bag, codec, settings, OrderReplay(prediction, settings)), str(err)


def _counters(pump: IngestPump, opener: RecordingOpener, part: OrderPart, alarms: AlarmReplay,
              gate: InputGate, two_processes: bool, order_error: str) -> dict:
    """Return the counters of a finished replay (summary.json ``counters``)."""
    source = opener.source
    comparator = alarms.comparator
    return {'ingest': pump.counters.as_dict(),
            'source_faults': dict(source.faults) if source else {},
            'source': source.report() if source else {},
            'order_tracking': part.counters,
            'comparator_blocks': comparator.blocks_processed,
            'comparator_samples': comparator.samples_processed,
            'events_dropped': alarms.events_dropped,
            'stale_at_end': [s.source for s in comparator.statuses() if s.level == STALE],
            'rerun_dropped': alarms.rerun_dropped,
            'rerun_error': alarms.rerun_error,
            'processes': 2 if two_processes else 1,
            'order_process_error': order_error,
            'rejected': gate.totals(),
            'tick_gaps_skipped': alarms.ticks_skipped}


def _raise_interrupt(signum: int, frame: Any) -> None:
    """SIGTERM handler: stop like Ctrl-C (the finally blocks clean up)."""
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _move_report(stage: Path, outdir: Path) -> None:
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
def staged_report(outdir: str | Path) -> Iterator[Path]:
    """
    Yield a temporary sibling folder to write a report in; it becomes ``outdir`` at the end.

    A block that fails or is interrupted (Ctrl-C, or SIGTERM, turned into
    KeyboardInterrupt while the block runs) leaves ``outdir`` as it was and
    no partial file (not even a partial replay.rrd); what was (not) written
    is logged as an error.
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
            log.error('%s; no report written, %s', what, kept)
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run_with_progress(pump: IngestPump, coverage: Coverage, provenance: dict, bag: str,
                       progress: bool) -> None:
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
