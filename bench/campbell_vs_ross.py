"""
Campbell diagram speed and memory: rotor_model against ROSS ``run_campbell``.

Friswell's example 5.9.1 rotor (bench/ross_rotor.py) refined to 96
Timoshenko elements (97 nodes x 6 = 582 DOF) in both codes; 50 speeds from 0
to 4000 rpm; the 12 lowest non-rigid modes (ROSS ``frequencies=12``; our
``count`` adds the two rigid modes, axial and torsional, which ROSS drops).
Each code runs in its own fresh worker process, so its peak memory is its
own: the resident-set growth during the analysis (ru_maxrss after minus
before) and the worker's total peak. Prints wall time, peak memory, the
speed ratio, and the largest frequency difference over all speeds and modes.
Targets: ours at least 20x faster, frequencies equal to 0.1 %.

ROSS is a bench extra (``pip install -e '.[bench]'``); set ROSS_PYTHON to
run it with another interpreter (a separate venv holding ross). ``--threads N``
caps the BLAS/OpenMP threads of both workers alike (default: inherited).
"""
import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
import ross_rotor

ELEMENTS = 96
SPEEDS_RPM = np.linspace(0.0, 4000.0, 50)
MODES = 12
TARGET_RATIO = 20.0
TARGET_AGREEMENT_PCT = 0.1


def _peak_rss_mb():
    """Peak resident set size of this process so far (MB; Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_ours():
    """
    Build and solve our Campbell diagram; return the worker's result dict.

    ``frequency_hz`` is (n_speeds, MODES), each row sorted ascending.
    """
    from rotor_model.assembly import build_model
    from rotor_model.campbell import campbell
    from rotor_model.config import load_config
    before = _peak_rss_mb()
    start = time.perf_counter()
    model = build_model(load_config(ross_rotor.rig_config(ELEMENTS, 'timoshenko')))
    built = time.perf_counter()
    result = campbell(model, SPEEDS_RPM * math.pi / 30, count=MODES + 2)
    done = time.perf_counter()
    elastic = [m for m in result.modes if m.family != 'rigid']
    table = np.sort(np.column_stack([m.frequency_hz for m in elastic]), axis=1)[:, :MODES]
    return {'code': 'rotor_model', 'ndof': model.ndof, 'build_s': built - start,
            'campbell_s': done - built, 'rss_growth_mb': _peak_rss_mb() - before,
            'rss_peak_mb': _peak_rss_mb(), 'frequency_hz': table.tolist()}


def run_ross():
    """Build and solve ROSS's Campbell diagram; return the worker's result dict."""
    before = _peak_rss_mb()
    start = time.perf_counter()
    rotor = ross_rotor.ross_rotor(ELEMENTS, 'timoshenko')
    built = time.perf_counter()
    result = rotor.run_campbell(SPEEDS_RPM * math.pi / 30, frequencies=MODES)
    done = time.perf_counter()
    table = np.sort(np.asarray(result.wd) / (2 * math.pi), axis=1)
    return {'code': 'ROSS', 'ndof': int(rotor.ndof), 'build_s': built - start,
            'campbell_s': done - built, 'rss_growth_mb': _peak_rss_mb() - before,
            'rss_peak_mb': _peak_rss_mb(), 'frequency_hz': table.tolist()}


def worker(code, out):
    """Run one code's analysis in this process and write its result JSON to ``out``."""
    result = run_ours() if code == 'ours' else run_ross()
    with open(out, 'w') as stream:
        json.dump(result, stream)


def spawn(code, python, threads=None):
    """Run ``worker(code)`` in a fresh ``python`` process; return its result dict."""
    env = dict(os.environ)
    if threads:
        env.update({name: str(threads) for name in
                    ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')})
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, 'result.json')
        command = [python, os.path.abspath(__file__), '--worker', code, '--out', out]
        print(f'running {code} ...', file=sys.stderr, flush=True)
        # ROSS's dependencies print set-up notices on stdout; keep them off ours.
        done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True, env=env)
        if done.returncode != 0:
            raise SystemExit(f'{code} worker failed ({done.returncode}):\n{done.stderr}')
        with open(out) as stream:
            return json.load(stream)


def main(argv=None):
    """
    Run both workers and print the comparison.

    Exit status 1 if the frequencies disagree (a correctness failure); a
    missed speed target is printed but depends on the machine.
    """
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--worker', choices=('ours', 'ross'), help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    parser.add_argument('--threads', type=int, help='BLAS/OpenMP threads of both workers')
    args = parser.parse_args(argv)
    if args.worker:
        worker(args.worker, args.out)
        return 0
    ours = spawn('ours', sys.executable, args.threads)
    theirs = spawn('ross', os.environ.get('ROSS_PYTHON', sys.executable), args.threads)
    print(f'Friswell 5.9.1 rotor, {ELEMENTS} Timoshenko elements, {ours["ndof"]} DOF '
          f'(ROSS {theirs["ndof"]}); {len(SPEEDS_RPM)} speeds 0-{SPEEDS_RPM[-1]:.0f} rpm; '
          f'{MODES} lowest modes; BLAS threads: {args.threads or "inherited"}')
    print(f'{"code":<12} {"build s":>8} {"campbell s":>11} {"RSS growth MB":>14} '
          f'{"peak RSS MB":>12}')
    for r in (ours, theirs):
        print(f'{r["code"]:<12} {r["build_s"]:8.3f} {r["campbell_s"]:11.3f} '
              f'{r["rss_growth_mb"]:14.1f} {r["rss_peak_mb"]:12.1f}')
    ratio = theirs['campbell_s'] / ours['campbell_s']
    difference = 100 * np.max(np.abs(np.array(ours['frequency_hz'])
                                     / np.array(theirs['frequency_hz']) - 1))
    print(f'speed ratio ROSS/ours (campbell): {ratio:.1f}x (target >= {TARGET_RATIO:.0f}x)')
    print(f'largest frequency difference: {difference:.2e} % '
          f'(target <= {TARGET_AGREEMENT_PCT} %)')
    print('speed target ' + ('met' if ratio >= TARGET_RATIO else 'MISSED') + ', agreement '
          + ('met' if difference <= TARGET_AGREEMENT_PCT else 'MISSED'))
    return 0 if difference <= TARGET_AGREEMENT_PCT else 1


if __name__ == '__main__':
    sys.exit(main())
