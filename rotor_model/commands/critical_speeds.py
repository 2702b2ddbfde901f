"""``rotor-model critical-speeds CONFIG [--speeds MIN:MAX:COUNT] [--orders ...] [--json]``."""
import argparse
import math
from typing import Any, TYPE_CHECKING

import numpy as np
from rotor_model.campbell import default_speeds, GRID_STEP, RANGE_FACTOR
from rotor_model.commands import (
    fmt_af,
    format_table,
    parse_range,
    positive_int,
    print_json,
)
from rotor_model.results import CampbellResult
from rotor_model.units import RPM_PER_RAD_S

if TYPE_CHECKING:
    from rotor_model.config import RigConfig

MODE_ORDER = ('tracked modes are numbered by damped natural frequency at the first speed '
              '(rigid modes first)')


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``critical-speeds`` subcommand."""
    p = sub.add_parser('critical-speeds', help='critical speeds with API 684 margins')
    p.add_argument('config', help='rig YAML file')
    add_range_options(p)
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def add_range_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--speeds``, ``--orders``, ``--count``, ``--quiet`` (campbell and critical-speeds)."""
    parser.add_argument('--speeds', metavar='MIN:MAX:COUNT',
                        help=f'reference-shaft speed grid in rpm (default 0 to {RANGE_FACTOR:.2f} '
                             f'x the maximum operating speed, steps of {100 * GRID_STEP:g} %% of '
                             'it; 6000 rpm assumed without operating_range)')
    parser.add_argument('--orders', help='comma-separated orders (default from the config)')
    parser.add_argument('--count', type=positive_int, default=12,
                        help='modes to track (default 12; raised to keep both members of a '
                             'pair)')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress bar on stderr (it is off anyway when stderr is not a '
                             'terminal)')


def requested_speeds(args: argparse.Namespace, config: 'RigConfig') -> np.ndarray:
    """Return the speed grid (rad/s) of ``--speeds``, or the library default grid."""
    if args.speeds:
        low, high, count = parse_range(args.speeds, '--speeds')
        return np.linspace(low, high, count) / RPM_PER_RAD_S
    return default_speeds(config)


def fmt_zeta(value: float) -> str:
    """Damping ratio for people: '0' when undamped, never '-0.0000'; small values in e-notation."""
    if value == 0.0 or not math.isfinite(value):
        return '0' if value == 0.0 else str(value)
    return f'{value:.4f}' if abs(value) >= 5e-5 else f'{value:.1e}'


def print_critical_table(result: CampbellResult) -> None:
    """Print the critical speeds of a CampbellResult as a table."""
    low, high = result.operating_range_rpm
    print(f'operating range {low:.0f}-{high:.0f} rpm')
    if not result.critical_speeds:
        print('no critical speeds in the analysed range')
        return
    rows = []
    for c in result.critical_speeds:
        inside = c.required_margin_pct > 0 and c.actual_margin_pct < c.required_margin_pct
        rows.append([f'{c.rpm:.0f}', f'{c.order:g}X', c.mode_index, f'{c.frequency_hz:.2f}',
                     c.family, c.whirl, fmt_zeta(c.damping_ratio), fmt_af(c.amplification_factor),
                     f'{c.required_margin_pct:.1f}', f'{c.actual_margin_pct:.1f}',
                     'VIOLATES' if inside else 'ok'])
    print(format_table(['rpm', 'order', 'mode', 'Hz', 'family', 'whirl', 'zeta', 'AF',
                        'req SM %', 'act SM %', 'API 684'], rows))


def print_analysis(result: CampbellResult) -> None:
    """Print how the grid was chosen, the critical-speed table and the instability onsets."""
    if result.speed_range_note:
        print(result.speed_range_note)
    print(MODE_ORDER)
    print_critical_table(result)
    if not result.instability_onsets:
        print(f'stability: no mode loses its damping in {result.speeds_rpm[0]:.0f}-'
              f'{result.speeds_rpm[-1]:.0f} rpm')
    for onset in result.instability_onsets:
        print(f'UNSTABLE: {onset.describe()}')


def analysis_document(result: CampbellResult) -> dict[str, Any]:
    """Return the JSON members campbell and critical-speeds share."""
    return {
        'orders': result.orders,
        'operating_range_rpm': list(result.operating_range_rpm),
        'speed_range_rpm': [result.speeds_rpm[0], result.speeds_rpm[-1]],
        'speed_range_note': result.speed_range_note,
        'mode_order': MODE_ORDER,
        'critical_speeds': [c.as_dict() for c in result.critical_speeds],
        'instability_onsets': [o.as_dict() for o in result.instability_onsets],
    }


def run(args: argparse.Namespace) -> int:
    """Compute and print the critical speeds."""
    from rotor_model.commands.campbell import compute  # campbell imports this module
    model, result = compute(args)
    if args.json:
        print_json(analysis_document(result))
        return 0
    print(f'{model.config.rig}: critical speeds (orders {result.orders})')
    print_analysis(result)
    return 0
