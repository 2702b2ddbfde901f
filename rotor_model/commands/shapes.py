"""``rotor-model shapes CONFIG [--speed RPM] [--count N] [--family F] [--plot PNG] [--json]``."""
import argparse
from typing import Optional

from rotor_model.assembly import RotorModel
from rotor_model.commands import (
    check_mode_count,
    format_table,
    load_model,
    mode_record,
    positive_int,
    print_json,
)
from rotor_model.modal import LATERAL_SHARE, modes, ORDERING, physical_modes
from rotor_model.results import FAMILIES, Mode
from rotor_model.shape_plot import dominant_part, plot_mode_shapes
from rotor_model.units import RPM_PER_RAD_S


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``shapes`` subcommand."""
    p = sub.add_parser('shapes', help='mode shapes along the driveline (fig. 21)')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--speed', type=float, default=0.0, help='reference speed, rpm (default 0)')
    p.add_argument('--count', type=positive_int, default=6,
                   help='physical modes to draw (default 6; a lateral pair is one mode)')
    p.add_argument('--family', choices=[f for f in FAMILIES if f != 'rigid'],
                   help='only modes of this family; lateral = every mode with at least '
                        f'{100 * LATERAL_SHARE:.0f} %% of its energy in shaft lateral motion '
                        '(modes coupled to an engine block included)')
    p.add_argument('--plot', metavar='FILE.png', help='PNG to write (optional with --json)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def _wanted(mode, family):
    if mode.is_rigid:
        return False
    if family == 'lateral':
        return mode.energy['lateral'] >= LATERAL_SHARE
    return family is None or mode.family == family


def select_modes(model: RotorModel, speed: float, count: int,
                 family: Optional[str] = None) -> list[list[Mode]]:
    """
    Return the lowest ``count`` physical modes at ``speed`` (rad/s) as Mode groups.

    Each group holds one mode, or the two members of a lateral pair (y and
    z planes, or backward and forward whirl; see
    :func:`rotor_model.modal.physical_modes`). ``family='lateral'`` selects
    by lateral energy fraction (>= :data:`rotor_model.modal.LATERAL_SHARE`).
    """
    wanted = max(1, count)
    solve = min(max(1, model.ndof // 2), 2 * wanted + 6 if family is None else 4 * wanted + 12)
    found = [m for m in modes(model, speed, solve) if _wanted(m, family)]
    return physical_modes(model, found)[:wanted]


def _record(model, group):
    """JSON record of a physical mode: the first member's fields, its members, the energy."""
    part, share = dominant_part(model, group[0])
    return dict(mode_record(group[0]), frequency_rpm=group[0].frequency_hz * 60.0,
                lateral_share=group[0].energy['lateral'], dominant_part=part,
                dominant_share=share,
                members=[dict(mode_record(m), frequency_rpm=m.frequency_hz * 60.0)
                         for m in group])


def run(args: argparse.Namespace) -> int:
    """Solve, list and (with --plot) draw the mode shapes."""
    model = load_model(args.config)
    check_mode_count(model, args.count)
    speed = args.speed / RPM_PER_RAD_S
    groups = select_modes(model, speed, args.count, args.family)
    if args.plot:
        plot_mode_shapes(model, groups, args.plot, model.config.rig, args.speed)
    if args.json:
        print_json({'speed_rpm': args.speed, 'plot': args.plot, 'mode_order': ORDERING,
                    'modes': [_record(model, g) for g in groups]})
        return 0
    print(f'{model.config.rig}: mode shapes at {args.speed:g} rpm '
          f'({len(groups)} physical modes; a pair is listed as one row)')
    rows = []
    for group in groups:
        part, share = dominant_part(model, group[0])
        rows.append(['+'.join(str(m.index) for m in group),
                     ' / '.join(f'{m.frequency_hz:.2f}' for m in group),
                     ' / '.join(f'{m.frequency_hz * 60:.0f}' for m in group), group[0].family,
                     ' / '.join(m.whirl for m in group),
                     f'{100 * group[0].energy["lateral"]:.0f}', f'{part} ({100 * share:.0f} %)'])
    print(format_table(['mode', 'Hz', 'rpm', 'family', 'whirl', 'lateral %',
                        'most kinetic energy'], rows))
    if args.plot:
        print(f'mode shapes written to {args.plot}')
    return 0
