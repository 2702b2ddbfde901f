"""
Reading a bag through BagSource: as shipped against rosbags alone, in the same run.

Reads the bag (``--bag DIR``, else a synthetic run-up bag of ``--minutes``
written by ``bench/replay_speed.py``'s writer into a temporary directory) in
fresh interpreters, alternately

* as shipped: the direct CDR decoders (``ingest/fast_cdr``) and the MCAP
  chunk reader (``ingest/mcap_chunks``);
* rosbags alone: rosbags reads every message and deserialises it, the
  codecs make the records (what BagSource did before issue 15),

and prints each one's CPU seconds of the read (``time.process_time``, the
imports and the first typestore left out as in ``replay_speed.py --child
read``: they are timed from the BagSource call), the ratio of the medians,
and whether both gave the same records (a digest of every stamp, name and
value). CPU time, not wall time: the ratio holds on a loaded machine.

Run: ``.venv/bin/python bench/bag_read.py [--bag /tmp/b15/runup_10min] [--runs 3]``.
"""
import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, 'bench'))

from child import json_child  # noqa: E402

MODES = ('shipped', 'rosbags')


def child(bag, mode):
    """Read ``bag`` once in this process as ``mode``; print one JSON line (CPU s, digest)."""
    import hashlib
    import time

    from rotor_monitor.ingest import bag_source
    from rotor_monitor.ingest.sources import BagSource
    if mode == 'rosbags':
        bag_source.fast_decoder = lambda typestore, msgtype: None
        bag_source.BagSource._chunk_messages = staticmethod(lambda *args: None)
    digest = hashlib.sha256()
    start = time.process_time()
    items = 0
    for record in BagSource(bag, rate=0.0):
        items += 1
        values = getattr(record, 'samples', None)
        if values is None:
            values = record.velocity_rad_s
        digest.update(f'{record.stamp_ns} {getattr(record, "names", "")} '
                      f'{getattr(record, "channels", "")} '
                      f'{getattr(record, "sample_rate_hz", "")}'.encode())
        digest.update(values.tobytes())
    print(json.dumps({'cpu_s': time.process_time() - start, 'items': items,
                      'digest': digest.hexdigest()}))


def run_child(bag, mode):
    """Run :func:`child` in a fresh interpreter; return its JSON result."""
    return json_child(os.path.abspath(__file__), '--child', mode, bag)


def main():
    """Read the bag both ways, alternately; print CPU seconds, their ratio, same records."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--bag', default='', help='a bag to read (default: write a run-up)')
    parser.add_argument('--minutes', type=float, default=10.0, help='length of the written bag')
    parser.add_argument('--runs', type=int, default=3, help='reads of each kind')
    args = parser.parse_args()
    workdir = ''
    bag = args.bag
    if not bag:
        from replay_speed import write_bag
        workdir = tempfile.mkdtemp(prefix='bag_read_')
        bag = os.path.join(workdir, 'runup')
        write_bag(bag, args.minutes)
    try:
        runs = {mode: [] for mode in MODES}
        for _ in range(args.runs):
            for mode in MODES:
                runs[mode].append(run_child(bag, mode))
    finally:
        if workdir:
            shutil.rmtree(workdir, ignore_errors=True)
    cpu = {mode: statistics.median(r['cpu_s'] for r in runs[mode]) for mode in MODES}
    same = len({r['digest'] for mode in MODES for r in runs[mode]}) == 1
    items = runs['shipped'][0]['items']
    for mode in MODES:
        each = ', '.join(f'{r["cpu_s"]:.2f}' for r in runs[mode])
        print(f'{mode:>8}: {cpu[mode]:6.2f} s CPU (median of {args.runs}: {each}), {items} items')
    print(f'   ratio: shipped / rosbags = {cpu["shipped"] / cpu["rosbags"]:.2f} '
          f'({cpu["rosbags"] / cpu["shipped"]:.1f}x faster); same records: {same}')


if __name__ == '__main__':
    if sys.argv[1:2] == ['--child']:
        child(sys.argv[3], sys.argv[2])
    else:
        main()
