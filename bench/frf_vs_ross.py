"""
FRF speed and memory: rotor_model against ROSS ``run_freq_response``, one run.

The rotor is Friswell's example 5.9.1 refined to 96 Timoshenko elements
(582 DOF), built by bench/ross_rotor.py in both codes. One input (horizontal
force at disk 1) and three outputs (disk 1 and disk 2 horizontal, disk 2
vertical), 201 frequencies 1-500 Hz. ROSS's ``run_freq_response`` takes
the rotor speed equal to the excitation frequency (synchronous) and keeps
the full ndof x ndof x nfreq receptance, mobility and accelerance arrays;
rotor_model solves the same synchronous problem with one sparse LU per
frequency (``harmonic_response`` with the speed per point) for the three
outputs only.

Each code runs in its own worker process so that peak memory (max RSS) is
its own; the parent prints wall time of the FRF computation, peak RSS, the
speed ratio and the agreement of the two results. Targets: at least 50x
faster, under 200 MB peak. Run: ``python bench/frf_vs_ross.py``.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
import ross_rotor

ELEMENTS = 96
BEAM = 'timoshenko'
FREQS_HZ = np.linspace(1.0, 500.0, 201)
DISK_POSITIONS_M = (0.5, 1.0)
# (disk, direction) of the input and the three outputs, in rotor_model's names;
# ROSS's lateral x/y are our y (horizontal) / z (vertical).
INPUT = (0, 'y')
OUTPUTS = ((0, 'y'), (1, 'y'), (1, 'z'))
ROSS_DIRECTION = {'y': 0, 'z': 1}
SPEED_TARGET = 50.0
MEMORY_TARGET_MB = 200.0


def peak_rss_mb():
    """Peak resident set size of this process so far, MB (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_ours():
    """Build and solve with rotor_model; returns (H (201, 3) complex, build s, FRF s)."""
    from rotor_model.assembly import build_model
    from rotor_model.config import load_config
    from rotor_model.forced import harmonic_response, SpeedTerms
    start = time.perf_counter()
    model = build_model(load_config(ross_rotor.rig_config(ELEMENTS, BEAM)))
    built = time.perf_counter()
    station = [f'shaft@{x} m' for x in DISK_POSITIONS_M]
    force = np.zeros(model.ndof, dtype=complex)
    force[model.dof(station[INPUT[0]], INPUT[1])] = 1.0
    outputs = [model.dof(station[d], direction) for d, direction in OUTPUTS]
    omega = 2 * np.pi * FREQS_HZ
    H = harmonic_response(model.M, model.C, model.K, force, omega, outputs,
                          SpeedTerms(model.G, model.Krd, omega))
    return H, built - start, time.perf_counter() - built


def run_ross():
    """Build and solve with ROSS; returns (H (201, 3) complex, build s, FRF s)."""
    start = time.perf_counter()
    rotor = ross_rotor.ross_rotor(ELEMENTS, BEAM)
    built = time.perf_counter()
    nodes = np.cumsum(ross_rotor.bay_elements(ELEMENTS))[:2]

    def dof(disk, direction):
        return int(rotor.number_dof * nodes[disk] + ROSS_DIRECTION[direction])
    result = rotor.run_freq_response(speed_range=2 * np.pi * FREQS_HZ)
    inp = dof(*INPUT)
    H = np.column_stack([result.freq_resp[dof(*out), inp, :] for out in OUTPUTS])
    return H, built - start, time.perf_counter() - built


def worker(code, path):
    """Run one code and store its FRFs, times and peak memory in ``path`` (npz)."""
    rss_start = peak_rss_mb()
    H, build_s, frf_s = (run_ours if code == 'ours' else run_ross)()
    np.savez(path, H=H, build_s=build_s, frf_s=frf_s, rss_start_mb=rss_start,
             rss_peak_mb=peak_rss_mb())
    return 0


def spawn(code):
    """Run a worker process for ``code`` and load its results."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f'{code}.npz')
        env = dict(os.environ, MPLBACKEND='Agg')
        # ROSS's imports print licence chatter; show a worker's output only if it fails.
        done = subprocess.run([sys.executable, os.path.abspath(__file__), '--worker', code,
                               '--out', path], env=env, capture_output=True, text=True)
        if done.returncode != 0:
            sys.stderr.write(done.stdout + done.stderr)
            raise SystemExit(f'{code} worker failed with status {done.returncode}')
        with np.load(path) as data:
            return {k: data[k].item() if data[k].ndim == 0 else data[k].copy()
                    for k in data.files}


def main(argv=None):
    """Run both codes, print times, memory, ratio and agreement; exit 1 on a missed target."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--worker', choices=('ours', 'ross'), help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    parser.add_argument('--json', action='store_true', help='print the numbers as JSON')
    args = parser.parse_args(argv)
    if args.worker:
        return worker(args.worker, args.out)
    ours = spawn('ours')
    ross = spawn('ross')
    ratio = ross['frf_s'] / ours['frf_s']
    rel = np.abs(ours['H'] - ross['H']) / np.abs(ross['H'])
    summary = {
        'rotor': f'Friswell 5.9.1, {ELEMENTS} {BEAM} elements, 582 DOF',
        'frequencies': int(FREQS_HZ.size), 'inputs': 1, 'outputs': len(OUTPUTS),
        'ours_frf_s': ours['frf_s'], 'ross_frf_s': ross['frf_s'], 'speed_ratio': ratio,
        'ours_build_s': ours['build_s'], 'ross_build_s': ross['build_s'],
        'ours_peak_rss_mb': ours['rss_peak_mb'], 'ross_peak_rss_mb': ross['rss_peak_mb'],
        'median_rel_diff': float(np.median(rel)), 'max_rel_diff': float(np.max(rel)),
    }
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f'{summary["rotor"]}: {FREQS_HZ.size} frequencies, 1 input, '
              f'{len(OUTPUTS)} outputs, rotor speed = excitation frequency')
        print(f'{"":12}{"FRF wall s":>12}{"build s":>10}{"peak RSS MB":>13}')
        for name, r in (('rotor_model', ours), ('ROSS', ross)):
            print(f'{name:12}{r["frf_s"]:12.3f}{r["build_s"]:10.2f}{r["rss_peak_mb"]:13.0f}')
        print(f'speed ratio ROSS/rotor_model: {ratio:.0f}x (target >= {SPEED_TARGET:.0f}x); '
              f'rotor_model peak {ours["rss_peak_mb"]:.0f} MB (target < '
              f'{MEMORY_TARGET_MB:.0f} MB)')
        print(f'agreement |H_ours - H_ROSS| / |H_ROSS|: median {summary["median_rel_diff"]:.1e}, '
              f'max {summary["max_rel_diff"]:.1e}')
    met = ratio >= SPEED_TARGET and ours['rss_peak_mb'] < MEMORY_TARGET_MB
    return 0 if met else 1


if __name__ == '__main__':
    sys.exit(main())
