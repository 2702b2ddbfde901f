"""``rotor-model campbell CONFIG [--speeds MIN:MAX:COUNT] [--orders ...] [--json] [--plot]``."""
import sys

import numpy as np

from rotor_model.campbell import campbell, default_speeds
from rotor_model.commands import load_model, parse_floats, parse_range, positive_int, \
    print_json, RPM_PER_RAD_S
from rotor_model.commands.critical_speeds import print_critical_table


def register(sub):
    """Add the ``campbell`` subcommand."""
    p = sub.add_parser('campbell', help='Campbell diagram and critical speeds')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--speeds', help='MIN:MAX:COUNT in rpm (default 0 to 1.25 x max operating)')
    p.add_argument('--orders', help='comma-separated orders (default from the config)')
    p.add_argument('--count', type=positive_int, default=12,
                   help='modes to track (default 12)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.add_argument('--plot', metavar='FILE.png', help='write the Campbell diagram')
    p.set_defaults(func=run)


def progress_bar(label):
    """Return a progress callable(i, n) drawing on stderr when it is a terminal."""
    if not sys.stderr.isatty():
        return None

    def show(i, n):
        filled = int(30 * i / n)
        sys.stderr.write(f'\r{label} [{"#" * filled}{"." * (30 - filled)}] {i}/{n}')
        if i == n:
            sys.stderr.write('\n')
        sys.stderr.flush()
    return show


def compute(args):
    """Run the Campbell analysis the arguments ask for."""
    model = load_model(args.config)
    if args.speeds:
        low, high, count = parse_range(args.speeds, '--speeds')
        speeds = np.linspace(low, high, count) / RPM_PER_RAD_S
    else:
        speeds = default_speeds(model.config)
    orders = parse_floats(args.orders, '--orders') if args.orders else None
    return model, campbell(model, speeds, args.count, orders,
                           progress=progress_bar('campbell'))


def campbell_document(result):
    """Return the JSON document of the CLI contract."""
    return {
        'speeds_rpm': result.speeds_rpm,
        'orders': result.orders,
        'modes': [{'index': m.index, 'family': m.family, 'whirl': m.whirl,
                   'frequency_hz': m.frequency_hz, 'damping_ratio': m.damping_ratio}
                  for m in result.modes],
        'critical_speeds': [c.as_dict() for c in result.critical_speeds],
    }


def run(args):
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
    print_critical_table(result)
    if args.plot:
        print(f'Campbell diagram written to {args.plot}')
    return 0
