"""
``rotor-monitor replay RECORDING --config CONFIG --report OUTDIR``: a recorded test vs the model.

RECORDING is a rosbag2 bag (directory, .db3 or .mcap) or a CAN log (.asc,
.blf, .trc, candump .log, also gzipped), decoded through the same DBC and
channel map.

    rotor-monitor replay RECORDING --config CONFIG --report OUTDIR
        [--params-file comparator_node.yaml] [--calibrate-out FREQS.yaml]
        [--dbc rig.dbc --speed-channel SHAFT=MSG ... --vibration-channel S=MSG:ID ...]
        [--no-rerun] [--catalog PATH|URL | --no-catalog] [--quiet]

Writes ``OUTDIR/report.html``, ``OUTDIR/summary.json`` and
``OUTDIR/replay.rrd``, and the run into the run catalog (``--catalog``,
:mod:`rotor_monitor.campaign.catalog`); ``--calibrate-out`` writes the measured
resonances in the YAML that ``rotor-model calibrate --measured`` reads.
The comparator runs with the comparator node's parameters (``--params-file``: the node's ROS 2
parameters YAML, e.g. config/comparator_node.yaml), so the alarm
history is the live node's.
"""
import argparse
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
import logging
import math
from pathlib import Path
import sys
from typing import Any

from rotor_model.errors import RotorModelError
from rotor_monitor.analysis.comparator import ComparatorConfig
from rotor_monitor.analysis.comparator_params import check_ranges, comparator_config, PARAMETERS
from rotor_monitor.ingest.can_codec import FRAME_FAULTS
from rotor_monitor.ingest.sources import MAX_LISTED
from rotor_monitor.offline.replay import replay, ReplaySettings, staged_report
import yaml


def comparator_from_params(path: str) -> ComparatorConfig:
    """
    Return the ComparatorConfig of a comparator_node parameters YAML (node defaults if '').

    Raises RotorModelError naming the file and the unknown or invalid parameter.
    """
    values = {name: spec[0] for name, spec in PARAMETERS.items()}
    if path:
        try:
            with open(path) as stream:
                document = yaml.safe_load(stream) or {}
        except (OSError, yaml.YAMLError) as err:
            raise RotorModelError(f'--params-file {path}: cannot read ({err})') from None
        if not isinstance(document, dict):
            raise RotorModelError(f'--params-file {path}: expected a ROS 2 parameters mapping')
        # Node sections as ROS 2 matches them: '/**', 'comparator_node', '/**/comparator_node'.
        keys = [k for k in document if str(k) == '/**' or
                str(k).rstrip('/').split('/')[-1] == 'comparator_node']
        if not keys:
            raise RotorModelError(f'--params-file {path}: no comparator_node section (has '
                                  f'{sorted(map(str, document))})')
        section = {}
        for key in keys:
            section.update(((document[key] or {}).get('ros__parameters', {})) or {})
        unknown = sorted(set(section) - set(values) - {'use_sim_time'})
        if unknown:
            raise RotorModelError(f'--params-file {path}: unknown comparator_node parameters '
                                  f'{unknown}; known: {sorted(values)}')
        section.pop('use_sim_time', None)
        values.update(section)
    try:
        check_ranges(values)
        return comparator_config(values)
    except (ValueError, TypeError, KeyError) as err:
        raise RotorModelError(f'--params-file {path}: {err}') from None


def register(subparsers: Any) -> None:
    """Add the ``replay`` subcommand."""
    p = subparsers.add_parser(
        'replay', help='replay a recorded bag against the predictions: order tracking, '
                       'measured vs predicted critical speeds, alarms, report')
    p.add_argument('bag', metavar='RECORDING',
                   help='rosbag2 directory or its .db3 / .mcap file, or a CAN log: .asc, .blf, '
                        '.trc, candump .log (each also .gz)')
    p.add_argument('--config', required=True, help='rig config YAML (rotor_model format)')
    p.add_argument('--report', required=True, metavar='OUTDIR',
                   help='directory for report.html, summary.json and replay.rrd')
    p.add_argument('--params-file', default='',
                   help="comparator_node parameters YAML (default: the node's defaults)")
    p.add_argument('--calibrate-out', default='', metavar='FILE',
                   help='write the measured resonances for rotor-model calibrate --measured')
    p.add_argument('--dbc', default='', help='DBC of raw CAN frames (default config/rig.dbc)')
    p.add_argument('--speed-channel', action='append', default=[], metavar='SHAFT=MSG[.SIG]',
                   help='raw CAN: speed channel (repeatable; default: the simulator map)')
    p.add_argument('--vibration-channel', action='append', default=[],
                   metavar='SENSOR=MSG[:ID]', help='raw CAN: accelerometer channel (repeatable)')
    p.add_argument('--sample-rate', type=float, default=0.0,
                   help='raw CAN: accelerometer rate Hz (0 = the DBC SampleRate)')
    p.add_argument('--speed-topic', default='speed', help="speed topic name (default 'speed')")
    p.add_argument('--vibration-topic', default='vibration',
                   help="vibration topic name (default 'vibration')")
    p.add_argument('--n-modes', type=int, default=16,
                   help='tracked modes of the prediction (default 16)')
    p.add_argument('--no-rerun', action='store_true', help='do not write replay.rrd')
    p.add_argument('--catalog', default='', metavar='PATH|URL',
                   help='run catalog: SQLite file or postgresql://... (default: '
                        '$XDG_DATA_HOME/rotor_monitor/catalog.sqlite)')
    p.add_argument('--no-catalog', action='store_true', help='do not write the run catalog')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--single-process', action='store_true',
                   help='track orders in this process too (default: a second process '
                        'reads the bag alongside; same results)')
    p.set_defaults(func=run)


@contextmanager
def _library_messages_on_stderr() -> Iterator[None]:
    """
    Show what the replay library logs for its user (warnings and errors) on stderr while open.

    E.g. 'rotor-monitor replay: interrupted; no report written, ...'; the
    handler goes again at the end (a CLI run in-process leaves no handler).
    """
    handler = logging.StreamHandler(sys.stderr)
    handler.setLevel(logging.WARNING)
    handler.setFormatter(logging.Formatter('rotor-monitor replay: %(message)s'))
    logger = logging.getLogger('rotor_monitor.offline')
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)


def run(args: argparse.Namespace) -> int:
    """Replay, write the report; return the exit status (0, or 2 for bad input)."""
    from rotor_monitor.analysis.resonance_pairing import calibration_document
    from rotor_monitor.offline.report import write_report
    outdir = Path(args.report)
    if outdir.exists() and not outdir.is_dir():
        raise RotorModelError(f'--report {outdir}: exists and is not a directory')
    if not Path(args.config).is_file():
        raise RotorModelError(f'--config {args.config}: no such file')
    if args.n_modes < 1:
        raise RotorModelError(f'--n-modes {args.n_modes}: must be >= 1')
    settings = ReplaySettings(
        comparator=comparator_from_params(args.params_file), n_modes=args.n_modes,
        dbc=args.dbc, speed_channels=tuple(args.speed_channel),
        vibration_channels=tuple(args.vibration_channel), sample_rate_hz=args.sample_rate,
        speed_topic=args.speed_topic, vibration_topic=args.vibration_topic,
        rerun_path='' if args.no_rerun else str(outdir / 'replay.rrd'),
        progress=not args.quiet, parallel=not args.single_process)
    # Written into a temporary sibling, renamed at the end: a failed or interrupted run
    # (Ctrl-C, SIGTERM) leaves the previous report untouched and no partial file.
    with _library_messages_on_stderr(), staged_report(outdir) as stage:
        result = replay(args.bag, args.config, settings if args.no_rerun else
                        replace(settings, rerun_path=str(stage / 'replay.rrd')))
        doc = write_report(result, stage, parallel=settings.parallel)
    if args.calibrate_out:
        calibration = calibration_document(result.resonances, result.comparisons,
                                           rig=result.prediction.rig, source=str(args.bag))
        if not calibration['measured']:
            print('rotor-monitor replay: no measured resonance, --calibrate-out not written',
                  file=sys.stderr)
        else:
            with open(args.calibrate_out, 'w') as stream:
                yaml.safe_dump(calibration, stream, sort_keys=False)
    print_summary(doc, outdir)
    if not args.no_catalog:
        from rotor_monitor.campaign.catalog import record_replay
        print('catalog: ' + record_replay(args.catalog, args.bag, args.config, args.params_file,
                                          doc, str(outdir)))
    return 0


def print_summary(doc: dict, outdir: Path) -> None:
    """Print a replay report's critical-speed table and what was missing (``doc`` its summary)."""
    rep = doc['replay']
    print(f'{doc["rig"]}: {rep["data_s"]:.1f} s of data in {rep["wall_s"]:.1f} s '
          f'({rep["real_time_factor"]:.0f}x real time)')
    print(f'{"order":>5} {"mode":>4} {"pred rpm":>9} {"meas rpm":>9} {"err %":>7} '
          f'{"pred AF":>7} {"meas AF":>7}  status')
    for c in doc['critical_speed_comparison']:
        if c['status'] == 'not reached':
            continue

        def cell(value, digits):
            return '-' if value is None or not math.isfinite(value) else f'{value:.{digits}f}'
        print(f'{c["order"]:>4g}x {c["mode_index"]:>4} {cell(c["predicted_rpm"], 0):>9} '
              f'{cell(c["measured_rpm"], 0):>9} {cell(c["error_pct"], 2):>7} '
              f'{cell(c["predicted_af"], 1):>7} {cell(c["measured_af"], 1):>7}  {c["status"]}')
    for line in doc['missing']:
        print(f'missing: {line}')
    for line in source_lines(doc['counters']):
        print(line)
    alarms = doc['alarms']['counts']
    raised = sum(n for key, n in alarms.items() if ':OK:' not in key and ':STALE:' not in key)
    print(f'{raised} alarm events; report: {outdir / "report.html"}')


def source_lines(counters: dict) -> list:
    """
    Return what the recording held beside the data, in lines (from a summary's ``counters``).

    CAN frames by kind and those the DBC did not decode, messages skipped by
    kind with the first case, topics not read.
    """
    source = counters.get('source') or {}
    ingest = counters.get('ingest') or {}
    lines = []
    if source.get('frames'):
        kinds = ', '.join(f'{n} {k}' for k, n in sorted(source['kinds'].items()))
        dropped = ', '.join(f'{k} {ingest[k]}' for k in FRAME_FAULTS if ingest.get(k))
        lines.append(f'CAN frames: {source["frames"]} ({kinds})'
                     + (f'; not decoded: {dropped}' if dropped else ''))
    for kind, n in source.get('faults', {}).items():
        lines.append(f'skipped: {n} {kind}; first: {source["first_fault"].get(kind, "")}')
    ignored = source.get('ignored_topics') or {}
    if ignored:
        listed = ', '.join(f'{topic} ({info["type"]}, '
                           f'{"?" if info["messages"] is None else info["messages"]})'
                           for topic, info in sorted(ignored.items())[:MAX_LISTED])
        lines.append(f'ignored topics ({len(ignored)}): {listed}')
    return lines
