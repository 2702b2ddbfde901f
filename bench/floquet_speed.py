"""
Floquet analysis of the SmEARF config at one speed: reduced model against two baselines.

Target: the whole U-joint parametric-stability evaluation at one speed after
model reduction (modal basis + eq. 5 assembly + monodromy over one period)
under 1 s wall. Baselines measured in the same run on the same machine:

1. the same reduced system integrated by adaptive scipy solve_ivp (DOP853,
   rtol 1e-10), the reference for accuracy; the spectral radii must agree;
2. the unreduced FE model (every DOF, identity basis) with the same Magnus
   step count: the cost per period without reduction (too few steps to be
   accurate for its kHz modes, so it is a lower bound on the unreduced cost).

Prints wall times, ratios and the spectral-radius difference.
"""
import argparse
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from rotor_model.commands import load_model  # noqa: E402
from rotor_model.ujoint_dynamics import build_ujoint_model, modal_basis, ModalBasis  # noqa: E402

TARGET_S = 1.0


def _timed(func):
    start = time.perf_counter()
    value = func()
    return value, time.perf_counter() - start


def main(argv=None):
    """Run the bench; exit status 1 when the target is missed or the radii disagree."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--config', default=os.path.join(ROOT, 'config', 'smearf_4hp.yaml'))
    parser.add_argument('--rpm', type=float, default=4200.0)
    parser.add_argument('--modes', type=int, default=30)
    args = parser.parse_args(argv)
    speed = args.rpm * 2 * math.pi / 60.0
    model = load_model(args.config)

    def reduced_run():
        basis = modal_basis(model, args.modes)
        reduced = build_ujoint_model(model, basis, harmonics=3)
        return reduced, reduced.floquet(speed)
    _, cold = _timed(reduced_run)        # imports, caches: not what a user waits for twice
    (reduced, fast), wall = _timed(reduced_run)
    steps = reduced.floquet_steps(speed)
    ref, wall_ivp = _timed(lambda: reduced.floquet(speed, method='ivp'))
    full_basis = ModalBasis(np.eye(model.ndof), np.ones(model.ndof))
    full, wall_full_build = _timed(lambda: build_ujoint_model(model, full_basis, harmonics=3))
    _, wall_full = _timed(lambda: full.floquet(speed, steps=steps))
    diff = abs(fast.spectral_radius - ref.spectral_radius)
    print(f'SmEARF U-joint Floquet at {args.rpm:.0f} rpm, {model.ndof} DOF -> '
          f'{reduced.basis.omega.size} modes, {steps} Magnus steps per period')
    print(f'  reduced (basis + eq. 5 + monodromy): {wall:.3f} s (first call {cold:.3f} s), '
          f'target < {TARGET_S:.1f} s')
    print(f'  baseline 1, same reduced system by solve_ivp DOP853: {wall_ivp:.3f} s '
          f'-> {wall_ivp / wall:.1f}x slower; |Δρ| = {diff:.2e}')
    print(f'  baseline 2, unreduced {2 * model.ndof}-state monodromy, same steps: '
          f'{wall_full_build + wall_full:.3f} s -> {(wall_full_build + wall_full) / wall:.1f}x '
          'slower')
    print(f'  spectral radius {fast.spectral_radius:.8f} (reduced Magnus), '
          f'{ref.spectral_radius:.8f} (reduced solve_ivp)')
    ok = wall < TARGET_S and diff < 1e-5
    print('PASS' if ok else 'FAIL')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
