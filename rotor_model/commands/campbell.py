"""``rotor-model campbell CONFIG [--speeds MIN:MAX:COUNT] [--orders ...] [--json] [--plot]``."""
import argparse
import sys
from typing import Any, Callable, Optional

from rotor_model.assembly import RotorModel
from rotor_model.campbell import campbell, default_speed_range
from rotor_model.commands import check_eigen_request, load_model, parse_floats, print_json
from rotor_model.commands.critical_speeds import (
    add_range_options,
    analysis_document,
    print_analysis,
    requested_speeds,
)
from rotor_model.commands.modes import warn_conditioning
from rotor_model.results import CampbellResult


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``campbell`` subcommand."""
    p = sub.add_parser('campbell', help='Campbell diagram and critical speeds')
    p.add_argument('config', help='rig YAML file')
    add_range_options(p)
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.add_argument('--plot', metavar='FILE.png', help='write the Campbell diagram')
    p.set_defaults(func=run)


def progress_bar(label: str) -> Optional[Callable[[int, int], None]]:
    """Return a progress callable(i, n) drawing on stderr when it is a terminal."""
    if not sys.stderr.isatty():
        return None

    def show(i: int, n: int) -> None:
        filled = int(30 * i / n)
        sys.stderr.write(f'\r{label} [{"#" * filled}{"." * (30 - filled)}] {i}/{n}')
        if i == n:
            sys.stderr.write('\n')
        sys.stderr.flush()
    return show


def compute(args: argparse.Namespace) -> tuple[RotorModel, CampbellResult]:
    """Run the Campbell analysis the arguments ask for."""
    model = load_model(args.config)
    warn_conditioning(model)
    speeds = requested_speeds(args, model.config)
    check_eigen_request('campbell', model, args.count, len(speeds))
    orders = parse_floats(args.orders, '--orders') if args.orders else None
    result = campbell(model, speeds, args.count, orders,
                      progress=None if args.quiet else progress_bar('campbell'))
    if not args.speeds:
        result.speed_range_note = default_speed_range(model.config)[1]
    return model, result


def campbell_document(result: CampbellResult) -> dict[str, Any]:
    """Return the JSON document of the CLI contract."""
    return dict(analysis_document(result), **{
        'speeds_rpm': result.speeds_rpm,
        'modes': [{'index': m.index, 'family': m.family, 'whirl': m.whirl,
                   'frequency_hz': m.frequency_hz, 'damping_ratio': m.damping_ratio}
                  for m in result.modes],
    })


def run(args: argparse.Namespace) -> int:
    """Compute, print, and plot the Campbell diagram."""
    model, result = compute(args)
    if args.plot:
        from rotor_model.plots import plot_campbell
        plot_campbell(result, args.plot, title=model.config.rig)
    if args.json:
        print_json(campbell_document(result))
        return 0
    print(f'{model.config.rig}: Campbell diagram, {len(result.speeds_rpm)} speeds '
          f'{result.speeds_rpm[0]:.0f}-{result.speeds_rpm[-1]:.0f} rpm, orders {result.orders}')
    print_analysis(result)
    if args.plot:
        print(f'Campbell diagram written to {args.plot}')
    return 0
