"""
The replay's prediction in fresh processes: solved (cold) against loaded from the cache (warm).

Each measurement is a new interpreter calling
:func:`rotor_monitor.offline.replay.kept_prediction` on a rig config, as a
test cell's replay processes do: first with the cache off (every process
solves), then twice with a new empty cache folder (the first solves and
stores, the second loads). Prints the CPU seconds of the call (imports
excluded, printed apart) and the cold / warm ratio, measured in this run.

Run: ``.venv/bin/python bench/prediction_cache.py [--config config/example_rig.yaml]
[--modes 16] [--repeat 3]``.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CHILD = r"""
import json, sys, time
t0 = time.process_time()
from rotor_model.config import load_config
from rotor_monitor.offline.replay import kept_prediction
rig = load_config(sys.argv[1])
t1 = time.process_time()
prediction, origin = kept_prediction(rig, int(sys.argv[2]))
t2 = time.process_time()
print(json.dumps({'import_s': t1 - t0, 'cpu_s': t2 - t1, 'source': origin['source'],
                  'criticals': len(prediction.critical_speeds)}))
"""


def one_process(config: str, n_modes: int, cache: str) -> dict:
    """Return the child's measurement with ROTOR_MONITOR_CACHE_DIR=``cache``."""
    env = dict(os.environ, ROTOR_MONITOR_CACHE_DIR=cache, PYTHONPATH=ROOT)
    done = subprocess.run([sys.executable, '-c', CHILD, config, str(n_modes)], env=env,
                          capture_output=True, text=True, cwd=ROOT)
    if done.returncode:
        raise SystemExit(f'the measuring process failed:\n{done.stderr[-3000:]}')
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    """Measure and print cold and warm CPU seconds and their ratio."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--config', default=os.path.join(ROOT, 'config', 'example_rig.yaml'))
    parser.add_argument('--modes', type=int, default=16, help='n_modes (the replay uses 16)')
    parser.add_argument('--repeat', type=int, default=3, help='pairs of fresh processes')
    args = parser.parse_args()
    cold, warm = [], []
    for _ in range(args.repeat):
        off = one_process(args.config, args.modes, 'off')
        with tempfile.TemporaryDirectory(prefix='prediction_cache_bench_') as folder:
            first = one_process(args.config, args.modes, folder)
            second = one_process(args.config, args.modes, folder)
        assert (off['source'], first['source'], second['source']) == \
            ('solved', 'solved', 'cache'), (off, first, second)
        assert off['criticals'] == second['criticals']
        cold.append(off['cpu_s'])
        warm.append(second['cpu_s'])
        print(f'cold (cache off) {off["cpu_s"]:.3f} s, first with cache (solve + store) '
              f'{first["cpu_s"]:.3f} s, warm (loaded) {second["cpu_s"]:.3f} s CPU; '
              f'imports {second["import_s"]:.2f} s', flush=True)
    c, w = statistics.median(cold), statistics.median(warm)
    print(f'median CPU of the prediction: cold {c:.3f} s, warm {w:.3f} s: {c / w:.0f}x less')


if __name__ == '__main__':
    main()
