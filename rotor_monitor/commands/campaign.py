"""
``rotor-monitor campaign``: many bags replayed into the run catalog, and their trends.

    rotor-monitor campaign replay PATHS... --config CONFIG [--catalog PATH|URL]
        [--workers N] [--scheduler ADDRESS] [--force] [--out DIR]
        [--params-file comparator_node.yaml] [--no-rerun]
    rotor-monitor campaign report [--catalog PATH|URL] [--rig NAME] --out DIR
        [--drift-tolerance 1%]

``replay`` replays each bag (or CAN log) into the catalog, in N local worker
processes or on a Dask cluster (``--scheduler tcp://host:8786``); exit status
0, or 1 when a bag failed. How the tasks run, are recorded and skipped:
:mod:`rotor_monitor.campaign.runner`. ``report`` writes the trend page of
:mod:`rotor_monitor.campaign.trends`.
"""
import os
from typing import Any

from rotor_model.errors import RotorModelError
from rotor_monitor.campaign.runner import campaign_replay, FAILED, SKIPPED


def register(subparsers: Any) -> None:
    """Add the ``campaign`` subcommand with ``replay`` and ``report``."""
    p = subparsers.add_parser('campaign', help='replay many bags into the run catalog; trend '
                                               'page of measured vs predicted criticals')
    sub = p.add_subparsers(dest='campaign_command', required=True, metavar='ACTION')
    r = sub.add_parser('replay', help='replay bags/logs into the catalog, in parallel')
    r.add_argument('paths', nargs='+', metavar='PATH', help='rosbag2 directories or files')
    r.add_argument('--config', required=True, help='rig config YAML (rotor_model format)')
    r.add_argument('--catalog', default='', metavar='PATH|URL',
                   help='SQLite file or postgresql://... (default: '
                        '$XDG_DATA_HOME/rotor_monitor/catalog.sqlite)')
    r.add_argument('--workers', type=int, default=max(1, os.cpu_count() or 1),
                   help='local worker processes (default: one per CPU)')
    r.add_argument('--scheduler', default='', metavar='ADDRESS',
                   help='Dask scheduler, e.g. tcp://127.0.0.1:8786 (default: local workers)')
    r.add_argument('--force', action='store_true', help='replay bags already in the catalog')
    r.add_argument('--out', default='', metavar='DIR',
                   help='parent of the report folders (default: beside the default catalog)')
    r.add_argument('--params-file', default='',
                   help="comparator_node parameters YAML (default: the node's defaults)")
    r.add_argument('--no-rerun', action='store_true', help='do not write replay.rrd')
    r.set_defaults(func=_run_replay)
    t = sub.add_parser('report', help='trend page (HTML + JSON) of the catalog')
    t.add_argument('--catalog', default='', metavar='PATH|URL',
                   help='SQLite file or postgresql://... (default: the user catalog)')
    t.add_argument('--rig', default='', help='only the runs of this rig (default: the rig of '
                                             'the most runs)')
    t.add_argument('--out', required=True, metavar='DIR', help='folder for trends.html/.json')
    t.add_argument('--drift-tolerance', default='1%',
                   help='a mode drifts when its fitted change over the campaign exceeds this '
                        'share of its predicted speed (default 1%%)')
    t.set_defaults(func=_run_report)


def _run_replay(args: Any) -> int:
    """Handle ``campaign replay``: 0 when every bag replayed or was skipped, else 1."""
    outcomes = campaign_replay(args.paths, args.config, args.catalog, args.out, args.workers,
                               args.scheduler, args.params_file, not args.no_rerun, args.force)
    failed = [o for o in outcomes if o.status == FAILED]
    for outcome in failed:
        print(f'failed: {outcome.bag}: {outcome.error}')
    print(f'{len(outcomes) - len(failed)} of {len(outcomes)} bags in the catalog '
          f'({sum(o.status == SKIPPED for o in outcomes)} already there)')
    return 1 if failed else 0


def _run_report(args: Any) -> int:
    """Handle ``campaign report``: write the trend page, print where it is."""
    from rotor_model.units import parse_quantity
    from rotor_monitor.campaign.trends import write_trends
    tolerance = parse_quantity(args.drift_tolerance, '', '--drift-tolerance')
    if not 0.0 < tolerance < 1.0:
        raise RotorModelError(f'--drift-tolerance {args.drift_tolerance}: give a share '
                              'between 0 and 100 %, e.g. 1%')
    paths = write_trends(args.catalog, args.out, rig=args.rig, tolerance=tolerance)
    for path in paths:
        print(path)
    return 0
