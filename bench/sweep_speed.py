"""
Speed of ``rotor-model sweep``: 9 values of the SmEARF mount stiffness scale.

Target: under 5 s wall for the whole sweep (model rebuilt per value, 10
tracked modes by sparse shift-invert). The baseline, measured in the same
run, is the same sweep with a dense eigen-solution of all modes per value;
the script prints both and their ratio, and exits 1 if the target is missed.
"""
import pathlib
import sys
import time

import numpy as np
from rotor_model import studies
from rotor_model.modal import modes

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'smearf_4hp.yaml'
PARAM = 'bodies.engine_block.mounts.stiffness_scale'
VALUES = np.geomspace(0.25, 4.0, 9)
TARGET_S = 5.0


def dense_sweep(document):
    """Baseline: rebuild and solve every mode densely at each value; returns frequencies."""
    result = []
    for value in VALUES:
        model = studies.build(studies.set_parameter(document, PARAM, value))
        result.append([m.frequency_hz for m in modes(model, 0.0, None) if not m.is_rigid][:10])
    return np.array(result)


def main():
    """Time both sweeps and print the comparison."""
    document = studies.load_document(CONFIG)
    studies.build(document)   # imports and caches warm
    start = time.perf_counter()
    dense = dense_sweep(document)
    baseline = time.perf_counter() - start
    start = time.perf_counter()
    result = studies.sweep(document, PARAM, VALUES, count=10)
    wall = time.perf_counter() - start
    lowest = np.sort(result.frequency_hz, axis=1)[:, :3]
    agree = np.allclose(lowest, dense[:, :3], rtol=1e-6)
    print(f'SmEARF sweep of {PARAM}, {len(VALUES)} values, {result.frequency_hz.shape[1]} modes')
    print(f'  dense all-mode baseline   {baseline:7.2f} s')
    print(f'  rotor-model sweep         {wall:7.2f} s   ({baseline / wall:.1f}x faster)')
    print(f'  lowest three modes agree with the dense solve: {agree}')
    print(f'  target < {TARGET_S:.0f} s: {"met" if wall < TARGET_S else "MISSED"}')
    return 0 if wall < TARGET_S and agree else 1


if __name__ == '__main__':
    sys.exit(main())
