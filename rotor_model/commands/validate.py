"""``rotor-model validate CONFIG``: check a config and summarise the model."""
import argparse
import sys

import numpy as np
from rotor_model.commands import format_table, load_model
from rotor_model.components import (
    bushing_radial_warnings,
    check_gear_speed_ratios,
    part_stiffness_rows,
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    p = sub.add_parser('validate', help='check a rig config and print a model summary')
    p.add_argument('config', help='rig YAML file')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print nodes, DOF, masses and derived part stiffnesses."""
    model = load_model(args.config)
    cfg = model.config
    check_gear_speed_ratios(cfg)
    print(f'{args.config}: OK — rig {cfg.rig!r}')
    print(f'  shafts {len(cfg.shafts)}, shaft nodes {model.n_shaft_nodes}, bodies '
          f'{len(cfg.bodies)}, DOF {model.ndof}')
    rows = []
    for shaft in cfg.shafts:
        first = model.node_shaft.index(shaft.name)
        nodes = model.node_shaft.count(shaft.name)
        dofs = np.arange(6 * first, 6 * (first + nodes), 6) + 4
        ux = np.zeros(model.ndof)
        ux[dofs] = 1.0
        rows.append([shaft.name, f'{shaft.length * 1e3:.1f}', nodes, f'{shaft.speed_ratio:g}',
                     f'{ux @ (model.M @ ux):.3f}'])
    if rows:
        print(format_table(['shaft', 'length mm', 'nodes', 'speed ratio', 'mass kg'], rows))
    for disk in cfg.disks:
        print(f'  disk {disk.name} at {disk.at}: {disk.mass:.3f} kg, '
              f'Ip {disk.polar_inertia:.4g} kg*m^2')
    for body in cfg.bodies:
        print(f'  body {body.name}: {body.mass:.3f} kg on {len(body.mounts)} mounts')
    stiffness = part_stiffness_rows(cfg)
    if stiffness:
        print(format_table(['part', 'model', 'from', 'derived stiffness'], stiffness))
    for warning in bushing_radial_warnings(cfg):
        print(f'warning: {warning}', file=sys.stderr)
    print(f'  total translating mass {model.total_mass():.3f} kg')
    print(f'  analysis orders {cfg.analysis_orders}')
    return 0
