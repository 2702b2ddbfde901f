"""
``rotor-model engine-orders CONFIG --at STATION --harmonics TABLE.yaml ...``.

Vibratory torque per shaft and coupling from the engine torque harmonics
across the speed range (coupling selection). TABLE.yaml holds
``harmonics: [{order: 0.5, amplitude: 40 N*m, amplitude_no_load: 5 N*m,
phase: 0 deg}, ...]`` (0-peak, full load; a plain list works too). Without
``--harmonics`` the torque comes from the config's ``engine.excitation``
(slider crank, firing, cylinder pressure CSV or Wiebe model).
"""
import argparse
from typing import Any

import numpy as np
from pydantic import ValidationError
from rotor_model.assembly import build_model
from rotor_model.commands import format_table, parse_range, print_json
from rotor_model.commands.frf import split_list
from rotor_model.config import Engine, load_config, parse_yaml
from rotor_model.engine_orders import (
    engine_order_response,
    EngineHarmonic,
    EngineOrderResult,
    read_harmonics,
)
from rotor_model.errors import RotorModelError
from rotor_model.forced import stations_of
from rotor_model.input_files import MAX_TABLE_BYTES, read_text
from rotor_model.units import RPM_PER_RAD_S


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``engine-orders`` subcommand."""
    p = sub.add_parser('engine-orders',
                       help='vibratory torque per shaft/coupling from engine harmonics')
    p.add_argument('config', help='rig YAML file (engine: {cylinders, strokes})')
    p.add_argument('--at', required=True, metavar='STATION',
                   help='crank station the engine torque acts on, e.g. "crank@start"')
    p.add_argument('--harmonics', metavar='TABLE.yaml',
                   help='harmonic table: [{order, amplitude, amplitude_no_load?, phase?}] '
                        '(default: gas + inertia torque from the config engine.excitation)')
    p.add_argument('--engine', metavar='ENGINE.yaml',
                   help='engine section to use instead of the config one: a YAML file with '
                        '"engine: {cylinders, strokes, excitation: {...}}"')
    p.add_argument('--load', type=float, default=1.0,
                   help='engine load, 0 = motoring .. 1 = full load (default 1)')
    p.add_argument('--per-cylinder', action='store_true',
                   help='the table is per cylinder; even firing sums the cylinders')
    p.add_argument('--reaction', metavar='BODY',
                   help='body taking the reaction torque (engine block)')
    p.add_argument('--speeds', metavar='MIN:MAX:COUNT',
                   help='reference speeds in rpm (default: the operating range, 200 points)')
    p.add_argument('--output', metavar='SENSOR[,SENSOR]', help='also report these responses')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.add_argument('--plot', metavar='FILE.png', help='plot torque against speed')
    p.set_defaults(func=run)


def read_yaml(path: str, option: str) -> Any:
    """Return the YAML document of the file ``path`` given to ``option``; one-line errors."""
    return parse_yaml(read_text(path, f'{option} file', MAX_TABLE_BYTES), f'{option}: {path}')


def load_table(path: str) -> list[EngineHarmonic]:
    """Harmonic table rows from a YAML file (``harmonics:`` list or a plain list)."""
    document = read_yaml(path, '--harmonics')
    rows = document.get('harmonics') if isinstance(document, dict) else document
    if not isinstance(rows, list) or not rows:
        raise RotorModelError(f'--harmonics: {path} needs a list "harmonics: [{{order, '
                              'amplitude}}, ...]"')
    return read_harmonics(rows, f'{path}: harmonics')


def load_engine(path: str) -> Engine:
    """Read the ``engine:`` mapping of an ENGINE.yaml file, validated like a rig config's."""
    document = read_yaml(path, '--engine')
    if not isinstance(document, dict) or not isinstance(document.get('engine'), dict):
        raise RotorModelError(f'--engine: {path} needs a mapping "engine: {{cylinders, strokes, '
                              'excitation}}"')
    try:
        return Engine.model_validate(document['engine'])
    except ValidationError as err:
        first = err.errors()[0]
        where = '.'.join(str(p) for p in first['loc'])
        message = first['msg'].removeprefix('Value error, ')
        raise RotorModelError(f'--engine: {path}: engine.{where}: {message}') from None


def plot_torque(result: EngineOrderResult, path: str, title: str) -> None:
    """Total torque per segment and per-order torque of the worst segment, PNG."""
    from rotor_model.plots import plt, save_figure, wrapped
    segments = result.segment_torque_nm()
    totals = {s: t.sum(axis=0) for s, t in segments.items()}
    worst = max(totals, key=lambda s: totals[s].max())
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for name, total in totals.items():
        top.semilogy(result.speeds_rpm, np.maximum(total, 1e-12), lw=1.2, label=name)
    top.set_ylabel('vibratory torque, sum of orders [N·m 0-pk]')
    top.legend(fontsize=7, ncol=3)
    top.grid(True, which='both', alpha=0.3)
    top.set_title(wrapped(title), fontsize=10)
    for o, order in enumerate(result.orders):
        bottom.plot(result.speeds_rpm, segments[worst][o], lw=1.2, label=f'{order:g} EO')
    bottom.set_ylabel(f'{worst} torque per order [N·m 0-pk]')
    bottom.set_xlabel('speed [rpm]')
    bottom.legend(fontsize=7, ncol=4)
    bottom.grid(True, alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def run(args: argparse.Namespace) -> int:
    """Compute the engine-order response and print/plot it."""
    cfg = load_config(args.config)
    if args.engine:
        cfg.engine = load_engine(args.engine)
    if args.speeds:
        low, high, count = parse_range(args.speeds, '--speeds')
        if low <= 0:
            raise RotorModelError(f'--speeds: {args.speeds!r} must start above 0 rpm')
        speeds_rpm = np.linspace(low, high, count)
    elif cfg.operating_range is not None:
        speeds_rpm = np.linspace(cfg.operating_range.min, cfg.operating_range.max,
                                 200) * RPM_PER_RAD_S
        speeds_rpm = speeds_rpm[speeds_rpm > 0]
    else:
        raise RotorModelError('--speeds not given and the config has no operating_range')
    outputs = split_list(args.output, '--output') if args.output else []
    model = build_model(cfg, [args.at] + stations_of(cfg, outputs))
    table = load_table(args.harmonics) if args.harmonics else None
    if table is None and (cfg.engine is None or cfg.engine.excitation is None):
        raise RotorModelError('--harmonics not given and the config has no engine.excitation; '
                              'give a harmonic table or the engine geometry and pressure')
    result = engine_order_response(
        model, args.at, table, speeds_rpm / RPM_PER_RAD_S,
        load=args.load, per_cylinder=args.per_cylinder, reaction=args.reaction,
        outputs=outputs)
    segments = result.segment_torque_nm()
    if args.plot:
        plot_torque(result, args.plot, f'{cfg.rig}: engine-order torque, load {args.load:g}')
    if args.json:
        print_json({
            'speeds_rpm': result.speeds_rpm, 'orders': result.orders, 'load': args.load,
            'segments': {s: {f'{o:g}': t[k] for k, o in enumerate(result.orders)}
                         for s, t in segments.items()},
            'total_nm': {s: t.sum(axis=0) for s, t in segments.items()},
            'outputs': {n: {f'{o:g}': np.abs(result.response[k, :, j])
                            for k, o in enumerate(result.orders)}
                        for j, n in enumerate(result.outputs)}})
        return 0
    source = args.harmonics or 'engine.excitation (gas + reciprocating inertia)'
    print(f'{cfg.rig}: engine-order torque (0-peak N*m) at load {args.load:g}, '
          f'{speeds_rpm.size} speeds {speeds_rpm[0]:.0f}-{speeds_rpm[-1]:.0f} rpm, '
          f'harmonics from {source}')
    rows = []
    for name, torque in segments.items():
        total = torque.sum(axis=0)
        k = int(np.argmax(total))
        o = int(np.argmax(torque.max(axis=1)))
        i = int(np.argmax(torque[o]))
        rows.append([name, f'{total[k]:.4g}', f'{result.speeds_rpm[k]:.0f}',
                     f'{result.orders[o]:g}', f'{torque[o, i]:.4g}',
                     f'{result.speeds_rpm[i]:.0f}'])
    print(format_table(['segment', 'max sum N*m', 'at rpm', 'worst EO', 'max N*m',
                        'at rpm'], rows))
    if result.outputs:
        print()
        print('responses (0-peak, m or rad): largest over the speeds per output')
        out_rows = []
        for j, name in enumerate(result.outputs):
            amplitude = np.abs(result.response[:, :, j])
            o, i = (int(n) for n in np.unravel_index(int(np.argmax(amplitude)), amplitude.shape))
            total = amplitude.sum(axis=0)
            k = int(np.argmax(total))
            out_rows.append([name, f'{total[k]:.4g}', f'{result.speeds_rpm[k]:.0f}',
                             f'{result.orders[o]:g}', f'{amplitude[o, i]:.4g}',
                             f'{result.speeds_rpm[i]:.0f}'])
        print(format_table(['output', 'max sum', 'at rpm', 'worst EO', 'max', 'at rpm'],
                           out_rows))
    if args.plot:
        print(f'plot written to {args.plot}')
    return 0
