"""``rotor-model shapes CONFIG [--speed RPM] [--count N] [--family F] --plot FILE.png``."""
from rotor_model.commands import format_table, load_model, mode_record, positive_int, \
    print_json, RPM_PER_RAD_S
from rotor_model.modal import modes
from rotor_model.results import FAMILIES
from rotor_model.shape_plot import dominant_part, plot_mode_shapes


def register(sub):
    """Add the ``shapes`` subcommand."""
    p = sub.add_parser('shapes', help='mode shapes along the driveline (fig. 21)')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--speed', type=float, default=0.0, help='reference speed, rpm (default 0)')
    p.add_argument('--count', type=positive_int, default=6,
                   help='elastic modes to draw (default 6)')
    p.add_argument('--family', choices=[f for f in FAMILIES if f != 'rigid'],
                   help='draw only modes of this family')
    p.add_argument('--plot', metavar='FILE.png', required=True, help='PNG to write')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def select_modes(model, speed, count, family=None):
    """Lowest ``count`` elastic modes at ``speed`` (rad/s), optionally of one family."""
    wanted = max(1, count)
    solve = wanted + 6 if family is None else 4 * wanted + 12
    found = [m for m in modes(model, speed, min(solve, model.ndof)) if not m.is_rigid]
    if family is not None:
        found = [m for m in found if m.family == family]
    return found[:wanted]


def run(args):
    """Solve, plot and list the mode shapes."""
    model = load_model(args.config)
    speed = args.speed / RPM_PER_RAD_S
    found = select_modes(model, speed, args.count, args.family)
    plot_mode_shapes(model, found, args.plot, model.config.rig, args.speed)
    parts = [dominant_part(model, m) for m in found]
    if args.json:
        print_json({'speed_rpm': args.speed, 'plot': args.plot,
                    'modes': [dict(mode_record(m), frequency_rpm=m.frequency_hz * 60.0,
                                   dominant_part=p[0], dominant_share=p[1])
                              for m, p in zip(found, parts)]})
        return 0
    print(f'{model.config.rig}: mode shapes at {args.speed:g} rpm')
    rows = [[m.index, f'{m.frequency_hz:.2f}', f'{m.frequency_hz * 60:.0f}', m.family, m.whirl,
             f'{p[0]} ({100 * p[1]:.0f} %)'] for m, p in zip(found, parts)]
    print(format_table(['mode', 'Hz', 'rpm', 'family', 'whirl', 'most kinetic energy'], rows))
    print(f'mode shapes written to {args.plot}')
    return 0
