"""
``rotor-model ujoint-stability CONFIG --misalignment 0:10:21 --speeds ...``: Floquet chart.

Every unstable interval is labelled: 'aligned' when the rig is unstable at
zero misalignment too (its own instability, e.g. rotating damping of a
forward lateral mode, named with its mode and mechanism) or 'parametric'
when the misalignment creates it (the nearest Floquet resonance condition).
"""
import argparse
import sys
from typing import Any

import numpy as np
from rotor_model.assembly import RotorModel
from rotor_model.campbell import default_speed_range, RANGE_FACTOR
from rotor_model.commands import format_table, load_model, parse_range, print_json
from rotor_model.errors import RotorModelError
from rotor_model.ujoint_dynamics import (
    classify_regions,
    modal_basis,
    ModalBasis,
    stability_map,
    StabilityMap,
    UnstableRegion,
)
from rotor_model.units import RPM_PER_RAD_S
from tqdm import tqdm


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``ujoint-stability`` subcommand."""
    p = sub.add_parser('ujoint-stability',
                       help='parametric (Floquet) stability over speed x U-joint misalignment')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--misalignment', default='0:10:21', metavar='MIN:MAX:COUNT',
                   help='joint angle in deg given to every U-joint (default 0:10:21)')
    p.add_argument('--speeds', metavar='MIN:MAX:COUNT',
                   help='reference speeds in rpm (default 10 %% to 125 %% of max operating)')
    p.add_argument('--harmonics', type=int, default=3,
                   help='coefficient orders 2, 4, ..., 2N kept (default 3)')
    p.add_argument('--modes', type=int, default=30, help='modal basis size (default 30)')
    p.add_argument('--reference', metavar='SHAFT',
                   help='shaft turning at constant speed (default: the first shaft)')
    p.add_argument('--quiet', action='store_true',
                   help='no progress bar on stderr (it is off anyway when stderr is not a '
                        'terminal)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.add_argument('--plot', metavar='FILE.png', help='write the stability chart')
    p.set_defaults(func=run)


def _speeds_rpm(model, text):
    if text:
        low, high, count = parse_range(text, '--speeds')
        if low <= 0:
            raise RotorModelError(f'--speeds {text}: Floquet needs speeds above 0 rpm')
        return np.linspace(low, high, count)
    # The range rule of the Campbell diagram (API 684's largest margin covered).
    top = default_speed_range(model.config)[0] * RPM_PER_RAD_S
    return np.linspace(0.1 * top / RANGE_FACTOR, top, 47)


def compute(args: argparse.Namespace) -> tuple[RotorModel, ModalBasis, StabilityMap]:
    """Build the stability map the arguments ask for; returns (model, basis, map)."""
    model = load_model(args.config)
    low, high, count = parse_range(args.misalignment, '--misalignment')
    if low < 0 or high >= 60:
        raise RotorModelError(f'--misalignment {args.misalignment}: angles must lie in '
                              '0 to 60 deg')
    if args.harmonics < 1:
        raise RotorModelError(f'--harmonics {args.harmonics}: must be >= 1')
    rpm = _speeds_rpm(model, args.speeds)
    basis = modal_basis(model, max(1, args.modes))
    rows = count + (0 if np.any(np.linspace(low, high, count) == 0.0) else 1)
    bar = tqdm(total=rows * rpm.size, desc='floquet', unit='speed', file=sys.stderr,
               leave=False, disable=True if args.quiet else None)

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)
    try:
        chart = stability_map(model, np.radians(np.linspace(low, high, count)),
                              rpm / RPM_PER_RAD_S, basis, args.harmonics, args.reference,
                              progress)
    finally:
        bar.close()
    return model, basis, chart


def stability_document(model: RotorModel, basis: ModalBasis, chart: StabilityMap,
                       regions: list[UnstableRegion]) -> dict[str, Any]:
    """Return the JSON document: grid, spectral radius, growth rate, labelled unstable ranges."""
    return {'rig': model.config.rig, 'speeds_rpm': chart.speeds_rpm,
            'misalignment_deg': chart.misalignment_deg,
            'spectral_radius': chart.spectral_radius, 'growth_rate': chart.growth_rate,
            'aligned_spectral_radius': chart.aligned_radius,
            'unstable_ranges': [r.as_dict() for r in regions]}


def plot_stability(chart: StabilityMap, path: str, title: str = '') -> None:
    """Growth-rate map over speed × misalignment with the unstable region outlined."""
    from rotor_model.plots import plt, save_figure
    fig, ax = plt.subplots(figsize=(9, 5.5), dpi=110)
    mesh = ax.pcolormesh(chart.speeds_rpm, chart.misalignment_deg, chart.growth_rate,
                         shading='nearest', cmap='coolwarm',
                         vmin=-np.abs(chart.growth_rate).max(),
                         vmax=np.abs(chart.growth_rate).max())
    fig.colorbar(mesh, ax=ax, label='largest Floquet exponent Re μ (1/s)')
    if chart.unstable.any() and chart.misalignment_deg.size > 1:
        ax.contour(chart.speeds_rpm, chart.misalignment_deg, chart.unstable.astype(float),
                   levels=[0.5], colors='black', linewidths=1.2)
    ax.set_xlabel('reference speed (rpm)')
    ax.set_ylabel('U-joint misalignment (deg)')
    ax.set_title(f'{title}\nparametric stability (black line: unstable boundary)',
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def run(args: argparse.Namespace) -> int:
    """Compute, print and plot the parametric stability chart."""
    model, basis, chart = compute(args)
    if args.plot:
        plot_stability(chart, args.plot, model.config.rig)
    regions = classify_regions(model, basis, chart)
    document = stability_document(model, basis, chart, regions)
    if args.json:
        print_json(document)
        return 0
    print(f'{model.config.rig}: Floquet stability, {chart.speeds_rpm.size} speeds '
          f'{chart.speeds_rpm[0]:.0f}-{chart.speeds_rpm[-1]:.0f} rpm x '
          f'{chart.misalignment_deg.size} angles {chart.misalignment_deg[0]:g}-'
          f'{chart.misalignment_deg[-1]:g} deg, {basis.omega.size} modes')
    if not regions:
        print('no instability on the grid (largest |ρ| '
              f'{chart.spectral_radius.max():.6f})')
    else:
        print(format_table(['angle deg', 'from rpm', 'to rpm', 'kind', 'mode and mechanism'],
                           [[f'{r.misalignment_deg:.2f}', f'{r.rpm_low:.0f}',
                             f'{r.rpm_high:.0f}', r.kind, r.label()] for r in regions]))
        print('aligned: unstable at 0 deg misalignment too (not caused by the U-joints); '
              'parametric: order·Ω = (ω_i + ω_j)/k')
    if args.plot:
        print(f'stability chart written to {args.plot}')
    return 0
