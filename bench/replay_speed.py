"""
Replay speed (multiple of real time) and memory against bag length.

Writes two synthetic run-up bags (4 channels, 10 kHz, 100 Hz tach with
angle; 2 and 10 minutes, 600 -> 6000 rpm through SDOF resonances at 1x and
2x) into a temporary directory, then replays each in a fresh process
through :func:`rotor_monitor.offline.replay.replay` (no report, no .rrd) and prints

* the replay speed as a multiple of real time (target >= 100x), timed from
  the call (a fresh interpreter's imports, about 1 s, are printed apart),
  with the order tracking in its second process (the default) and in one
  process; as same-run baselines, the speed of only reading the bag through
  BagSource and of reading it into the bare Comparator core with the live
  node's defaults (its DSP and alarm logic, which the replay runs unchanged;
  the replay leaves out only the order amplitudes no alarm uses);
* the peak RSS of the replay's main and order-tracking processes and the
  ratio 10-min / 2-min (memory independent of bag length: close to 1).

Run: ``.venv/bin/python bench/replay_speed.py [--minutes 10] [--keep DIR]``.
"""
import argparse
import json
import math
import os
import resource
import shutil
import sys
import tempfile
import time

from child import json_child
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

FS = 10000.0
CHANNELS = ('pb_y', 'pb_z', 'block_y', 'block_z')
START_NS = 1_767_225_600 * 1_000_000_000
BLOCK = 4096
CONFIG = os.path.join(ROOT, 'config', 'example_rig.yaml')
MODES = ('read', 'comparator', 'replay', 'replay_one_process')
# The bags' resonances: (order, critical rpm, damping ratio, displacement scale m, channel gains)
RESONANCES = [(1.0, 2000.0, 0.03, 2e-6, (1.0, 0.5, 0.2, 0.1)),
              (2.0, 1500.0, 0.04, 1e-6, (0.2, 0.3, 1.0, 0.8)),
              (1.0, 4500.0, 0.05, 1e-6, (0.6, 1.0, 0.1, 0.3))]


def write_bag(path, minutes, seed=0):
    """Write a synthetic 600 -> 6000 rpm run-up bag of ``minutes`` to ``path``; return its span."""
    from rotor_monitor.records import SpeedSample, VibrationBlock
    from rotor_monitor.ros.bag_writer import BagRecorder
    duration = 60.0 * minutes
    rng = np.random.default_rng(seed)
    w0, w1 = 600.0 * math.pi / 30.0, 6000.0 * math.pi / 30.0

    def speed(t):
        return w0 + (w1 - w0) * t / duration

    def angle(t):
        return w0 * t + 0.5 * (w1 - w0) * t * t / duration

    with BagRecorder(path, 'mcap') as bag:
        next_tach = 0.0
        for start in range(0, int(duration * FS) - BLOCK + 1, BLOCK):
            t = (start + np.arange(BLOCK)) / FS
            while next_tach < t[-1] + 1.0 / FS:
                bag.write(SpeedSample(START_NS + int(round(next_tach * 1e9)), ('xhd',),
                                      np.array([speed(next_tach)]),
                                      np.array([angle(next_tach) % (2 * math.pi)])))
                next_tach += 0.01
            omega, theta = speed(t), angle(t)
            x = rng.normal(0.0, 0.05, (BLOCK, len(CHANNELS)))
            for order, critical, zeta, scale, gains in RESONANCES:
                r = omega * 30.0 / math.pi / critical
                disp = scale * r ** 2 / (1.0 - r ** 2 + 2j * zeta * r)
                acc = np.real(-(order * omega) ** 2 * disp * np.exp(1j * order * theta))
                x += acc[:, None] * np.array(gains)[None, :]
            bag.write(VibrationBlock(START_NS + int(round(start / FS * 1e9)), FS, CHANNELS,
                                     x.astype(np.float32)))
    return duration


def child(bag, mode):
    """Replay (or only read) ``bag`` in this process; print one JSON line with time and RSS."""
    t0 = time.perf_counter()
    from rotor_monitor.analysis.comparator import Comparator
    from rotor_monitor.analysis.prediction import compute_prediction
    from rotor_monitor.ingest.sources import BagSource
    from rotor_monitor.offline.replay import replay, ReplaySettings
    from rotor_monitor.records import SpeedSample
    imports_s = time.perf_counter() - t0
    if mode == 'comparator':
        comparator = Comparator()
        comparator.on_prediction(compute_prediction(CONFIG))
    start = time.perf_counter()
    if mode == 'read':
        items = sum(1 for _ in BagSource(bag, rate=0.0))
    elif mode == 'comparator':
        items = 0
        for item in BagSource(bag, rate=0.0):
            items += 1
            if isinstance(item, SpeedSample):
                comparator.on_speed(item)
            else:
                comparator.on_vibration(item)
    else:
        result = replay(bag, CONFIG, ReplaySettings(progress=False, parallel=mode == 'replay'))
        items = result.coverage.blocks + result.coverage.speed_samples
        found = [(r.order, r.rpm, r.amplification_factor) for r in result.resonances]
    wall = time.perf_counter() - start
    print(json.dumps({
        'wall_s': wall, 'imports_s': imports_s, 'items': items,
        'resonances': found if mode.startswith('replay') else [],
        'maxrss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        'children_maxrss_mb': resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0}))


def run_child(bag, mode):
    """Run :func:`child` in a fresh interpreter; return its JSON result."""
    return json_child(os.path.abspath(__file__), '--child', mode, bag)


def main():
    """Write the bags, replay them, print speed and memory ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='long bag length')
    parser.add_argument('--short-minutes', type=float, default=2.0, help='short bag length')
    parser.add_argument('--keep', default='', help='write the bags here and keep them')
    parser.add_argument('--child', nargs=2, metavar=('MODE', 'BAG'), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child[1], args.child[0])
        return 0
    workdir = args.keep or tempfile.mkdtemp(prefix='replay_speed_')
    results = {}
    for label, minutes in (('short', args.short_minutes), ('long', args.minutes)):
        bag = os.path.join(workdir, f'runup_{minutes:g}min')
        if not os.path.exists(bag):
            t0 = time.perf_counter()
            write_bag(bag, minutes)
            print(f'wrote {bag} ({minutes:g} min, {len(CHANNELS)} ch, {FS:g} Hz) in '
                  f'{time.perf_counter() - t0:.0f} s', file=sys.stderr)
        results[label] = (minutes, {mode: run_child(bag, mode) for mode in MODES})
    for label, (minutes, runs) in results.items():
        data_s = 60.0 * minutes
        rep, single = runs['replay'], runs['replay_one_process']
        print(f'{minutes:>4g} min bag: replay {rep["wall_s"]:5.1f} s = '
              f'{data_s / rep["wall_s"]:6.1f}x real time (target >= 100x; order tracking in a '
              f'second process); with a fresh process\'s imports ({rep["imports_s"]:.1f} s) '
              f'{data_s / (rep["wall_s"] + rep["imports_s"]):6.1f}x; in one process '
              f'{data_s / single["wall_s"]:6.1f}x')
        print(f'{"":>14}baselines: bag read only {data_s / runs["read"]["wall_s"]:6.1f}x, '
              f'read + comparator core only {data_s / runs["comparator"]["wall_s"]:6.1f}x; '
              f'replay / comparator core {rep["wall_s"] / runs["comparator"]["wall_s"]:.2f}; '
              f'peak RSS {rep["maxrss_mb"]:.0f} MB + {rep["children_maxrss_mb"]:.0f} MB '
              f'order process (one process {single["maxrss_mb"]:.0f} MB, read only '
              f'{runs["read"]["maxrss_mb"]:.0f} MB)')
        print(f'{"":>14}identified (order rpm AF, true in brackets): ' + ', '.join(
            f'{order:g}x {rpm:.0f} rpm AF {af:.1f}' + ''.join(
                f' ({c:.0f}, {0.5 / z:.1f})' for o, c, z, _, _ in RESONANCES
                if o == order and abs(rpm / c - 1.0) < 0.05)
            for order, rpm, af in rep['resonances']))
    print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (the ratios need '
          'an idle machine)')
    short, long_ = results['short'][1]['replay'], results['long'][1]['replay']
    print(f'peak RSS ratio {args.minutes:g} min / {args.short_minutes:g} min: '
          f'{long_["maxrss_mb"] / short["maxrss_mb"]:.2f} main, '
          f'{long_["children_maxrss_mb"] / short["children_maxrss_mb"]:.2f} order process '
          '(1.0 = independent of bag length)')
    if not args.keep:
        shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
