"""``rotor-model modes CONFIG [--speed RPM] [--count N] [--json]``."""
import argparse
import sys

from rotor_model.assembly import RotorModel
from rotor_model.commands import (
    check_eigen_request,
    format_table,
    load_model,
    mode_record,
    positive_int,
    print_json,
)
from rotor_model.commands.critical_speeds import fmt_zeta
from rotor_model.modal import conditioning_warnings, modes, ORDERING
from rotor_model.units import RPM_PER_RAD_S


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``modes`` subcommand."""
    p = sub.add_parser('modes', help='natural frequencies and mode types at one speed')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--speed', type=float, default=0.0, help='reference speed, rpm (default 0)')
    p.add_argument('--count', type=positive_int, default=12,
                   help='number of lowest modes (default 12)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def warn_conditioning(model: RotorModel) -> list[str]:
    """Print the model's conditioning warnings on stderr (one line each) and return them."""
    lines = conditioning_warnings(model)
    for line in lines:
        print(f'warning: {line}', file=sys.stderr)
    return lines


def run(args: argparse.Namespace) -> int:
    """Solve and print the modes."""
    model = load_model(args.config)
    check_eigen_request('modes', model, args.count)
    warnings = warn_conditioning(model)
    result = modes(model, args.speed / RPM_PER_RAD_S, args.count)
    if args.json:
        print_json({'speed_rpm': args.speed, 'mode_order': ORDERING, 'warnings': warnings,
                    'modes': [mode_record(m) for m in result]})
        return 0
    print(f'{model.config.rig}: modes at {args.speed:g} rpm ({model.ndof} DOF), ordered '
          f'{ORDERING}')
    rows = [[m.index, f'{m.frequency_hz:.3f}', f'{m.frequency_hz * 60:.0f}',
             fmt_zeta(m.damping_ratio), fmt_zeta(m.log_dec), m.whirl, m.family] for m in result]
    print(format_table(['mode', 'Hz', 'cpm', 'zeta', 'log dec', 'whirl', 'family'], rows))
    return 0
