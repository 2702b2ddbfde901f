"""
Campaign speed: the full replay with replay.rrd and report.html, and the worker speed-up.

Two measurements, each against a baseline measured in the same run:

* the full ``rotor-monitor replay`` work (replay with ``replay.rrd``, then
  ``report.html`` and ``summary.json``) on the 10-minute synthetic run-up
  bag of ``bench/replay_speed.py``, as a multiple of real time (target >=
  100x), in a fresh process each, with the rig's prediction already in the
  on-disk prediction cache (every bag of a rig after its first, what a
  campaign pays) and with an empty cache (the first bag after a config
  change: the Campbell solve included); baseline: the same without any
  .rrd;
* a campaign of ``--bags`` synthetic bags (``--bag-seconds`` each,
  different seeds) through ``rotor_monitor.campaign.runner.campaign_replay`` with
  2 local workers against 1 worker (target >= 1.7x the one-worker
  throughput), each into a fresh SQLite catalog, with .rrd and reports.

Run: ``.venv/bin/python bench/campaign.py [--bags 20] [--bag-seconds 30] [--keep DIR]``.
The machine must be otherwise idle for the speed-up to mean anything: two
workers need two free cores.
"""
import argparse
import io
import json
import os
import shutil
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, 'bench'))

from child import json_child  # noqa: E402
from replay_speed import CONFIG, write_bag  # noqa: E402

# (mode, prediction cache): the cold run first, it fills the cache the others read.
FULL_MODES = (('rrd_cold', 'empty'), ('rrd_columns', 'warm'), ('no_rrd', 'warm'))


def child(bag, mode, outdir):
    """Replay ``bag`` with the report in this process as ``mode``; print one JSON line."""
    from rotor_monitor.offline.replay import replay, ReplaySettings
    from rotor_monitor.offline.report import write_report
    start = time.perf_counter()
    rrd = '' if mode == 'no_rrd' else os.path.join(outdir, 'replay.rrd')
    settings = ReplaySettings(progress=False, rerun_path=rrd)
    result = replay(bag, CONFIG, settings)
    replayed = time.perf_counter() - start
    write_report(result, outdir, parallel=settings.parallel)  # as rotor-monitor replay does
    print(json.dumps({'wall_s': time.perf_counter() - start, 'replay_s': replayed,
                      'data_s': result.duration_s,
                      'prediction': result.counters['prediction']['source']}))


def run_child(bag, mode, outdir, cache_dir):
    """Run :func:`child` in a fresh interpreter with ``cache_dir``; return its JSON result."""
    return json_child(os.path.abspath(__file__), '--child', mode, bag, outdir,
                      env=dict(os.environ, ROTOR_MONITOR_CACHE_DIR=cache_dir))


def campaign_throughput(bags, workers, workdir):
    """Replay ``bags`` with ``workers`` local workers into a fresh catalog; return data_s/s."""
    from rotor_monitor.campaign.runner import campaign_replay, OK
    target = os.path.join(workdir, f'catalog_{workers}.sqlite')
    if os.path.exists(target):  # a kept workdir: a fresh catalog, nothing skipped
        os.remove(target)
    start = time.perf_counter()
    outcomes = campaign_replay(bags, CONFIG, target, os.path.join(workdir, f'reports_{workers}'),
                               workers=workers, stream=io.StringIO())
    wall = time.perf_counter() - start
    assert all(o.status == OK for o in outcomes), [o.error for o in outcomes if o.error]
    return sum(o.data_s for o in outcomes) / wall, wall


def full_replay(workdir, minutes):
    """Time the full replay of a ``minutes`` bag with .rrd and report against its baselines."""
    bag = os.path.join(workdir, f'runup_{minutes:g}min')
    if not os.path.exists(bag):
        write_bag(bag, minutes)
    cache_dir = os.path.join(workdir, 'prediction_cache')
    shutil.rmtree(cache_dir, ignore_errors=True)
    full = {mode: run_child(bag, mode, os.path.join(workdir, f'full_{mode}'), cache_dir)
            for mode, _ in FULL_MODES}
    full_load = os.getloadavg()[0]
    for mode, cache in FULL_MODES:
        wanted = 'solved' if cache == 'empty' else 'cache'
        assert full[mode]['prediction'] == wanted, (mode, full[mode]['prediction'])
    data_s = full['rrd_columns']['data_s']
    factor = {mode: data_s / r['wall_s'] for mode, r in full.items()}
    warm, cold = full['rrd_columns'], full['rrd_cold']
    print(f'full replay with replay.rrd + report.html, {minutes:g} min bag: '
          f'{warm["wall_s"]:.1f} s = {factor["rrd_columns"]:.1f}x real time with the rig\'s '
          f'prediction cached (target >= 100x; replay {warm["replay_s"]:.1f} s, report '
          f'{warm["wall_s"] - warm["replay_s"]:.1f} s; load average {full_load:.1f} on '
          f'{os.cpu_count()} CPUs)')
    print(f'  first bag of a rig (empty prediction cache, Campbell solved): '
          f'{cold["wall_s"]:.1f} s = {factor["rrd_cold"]:.1f}x; baseline without .rrd '
          f'{factor["no_rrd"]:.1f}x (.rrd cost '
          f'{warm["wall_s"] - full["no_rrd"]["wall_s"]:+.1f} s)')


def main():
    """Write the bags, time the full replay and the campaign, print the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='full-replay bag length')
    parser.add_argument('--bags', type=int, default=20, help='campaign bags')
    parser.add_argument('--bag-seconds', type=float, default=30.0, help='campaign bag length')
    parser.add_argument('--keep', default='', help='write the bags here and keep them')
    parser.add_argument('--campaign-only', action='store_true',
                        help='measure only the worker speed-up (not the 10-minute replay)')
    parser.add_argument('--child', nargs=3, metavar=('MODE', 'BAG', 'OUT'),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child[1], args.child[0], args.child[2])
        return 0
    workdir = args.keep or tempfile.mkdtemp(prefix='campaign_bench_')
    # The bench's own prediction cache (never the user's); both campaign runs find it warm.
    os.environ['ROTOR_MONITOR_CACHE_DIR'] = os.path.join(workdir, 'prediction_cache')
    if not args.campaign_only:
        full_replay(workdir, args.minutes)
    bags = []
    for i in range(args.bags):
        path = os.path.join(workdir, f'campaign_{i:02d}')
        if not os.path.exists(path):
            write_bag(path, args.bag_seconds / 60.0, seed=100 + i)
        bags.append(path)
    from rotor_model.config import load_config
    from rotor_monitor.offline.replay import prediction_for, ReplaySettings
    prediction_for(load_config(CONFIG), ReplaySettings().n_modes)
    one, one_wall = campaign_throughput(bags, 1, workdir)
    two, two_wall = campaign_throughput(bags, 2, workdir)
    print(f'campaign of {args.bags} bags x {args.bag_seconds:g} s: 1 worker {one_wall:.1f} s '
          f'({one:.1f}x real time), 2 workers {two_wall:.1f} s ({two:.1f}x real time): '
          f'speed-up {two / one:.2f} (target >= 1.7; {os.cpu_count()} CPUs, load average '
          f'{os.getloadavg()[0]:.1f})')
    if not args.keep:
        shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
