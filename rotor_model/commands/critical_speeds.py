"""``rotor-model critical-speeds CONFIG [--json]``."""
from rotor_model.campbell import campbell
from rotor_model.commands import fmt_af, format_table, load_model, positive_int, print_json


def register(sub):
    """Add the ``critical-speeds`` subcommand."""
    p = sub.add_parser('critical-speeds', help='critical speeds with API 684 margins')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--count', type=positive_int, default=12,
                   help='modes to track (default 12)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def print_critical_table(result):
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
                     c.family, c.whirl, f'{c.damping_ratio:.4f}', fmt_af(c.amplification_factor),
                     f'{c.required_margin_pct:.1f}', f'{c.actual_margin_pct:.1f}',
                     'VIOLATES' if inside else 'ok'])
    print(format_table(['rpm', 'order', 'mode', 'Hz', 'family', 'whirl', 'zeta', 'AF',
                        'req SM %', 'act SM %', 'API 684'], rows))


def run(args):
    """Compute and print the critical speeds."""
    model = load_model(args.config)
    result = campbell(model, count=args.count)
    if args.json:
        print_json({'critical_speeds': [c.as_dict() for c in result.critical_speeds]})
        return 0
    print(f'{model.config.rig}: critical speeds (orders {result.orders})')
    print_critical_table(result)
    return 0
