"""
``rotor-model ujoint CONFIG [--speed RPM] [--json] [--plot FILE.png]``: U-joint kinematics.

With ``--speed`` also the eq. 5 steady state there: the kinematic inertia
torque, the joints' bending couples of ``--torque`` and the unbalance forces
F_imb (``--at/--me/--phase``, or the ``unbalance`` lists of the config's
sensors), read at ``--output`` (sensors or STATION:DIR, default the sensors).
"""
import argparse
import math
from typing import Any, Sequence

import numpy as np
from rotor_model.assembly import build_model, RotorModel
from rotor_model.commands import format_table, parse_range, print_json
from rotor_model.commands.frf import split_list
from rotor_model.commands.unbalance import command_unbalances
from rotor_model.config import load_config, RigConfig
from rotor_model.errors import RotorModelError
from rotor_model.forced import DofSpec, output_matrix, stations_of, Unbalance
from rotor_model.ujoint import chain_harmonics, chain_kinematics, fluctuation_sweep
from rotor_model.ujoint_dynamics import (
    build_ujoint_model,
    driveline_kinematics,
    DrivelineKinematics,
    modal_basis,
    torsional_criticals,
    UJointModel,
    UNSTABLE_TOL,
)
from rotor_model.units import RPM_PER_RAD_S

_RESPONSE_ORDERS = (1, 2, 4)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``ujoint`` subcommand."""
    p = sub.add_parser('ujoint', help='U-joint speed fluctuation of every shaft (eq. 4, fig. 8)')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--speed', type=float, metavar='RPM',
                   help='reference speed in rpm: also solve the eq. 5 steady state and '
                        'Floquet there (default: none, the sweep only)')
    p.add_argument('--harmonics', type=int, default=4,
                   help='orders 2, 4, ..., 2N of the expansion (default 4)')
    p.add_argument('--sweep', default='0:10:11', metavar='MIN:MAX:COUNT',
                   help='misalignment sweep in deg applied to every U-joint (default 0:10:11)')
    p.add_argument('--reference', metavar='SHAFT',
                   help='shaft turning at constant speed (default: the first shaft)')
    p.add_argument('--torque', type=float, default=0.0, metavar='N*m',
                   help='torque carried through the joints, for their bending couples, N*m '
                        '(default 0)')
    p.add_argument('--modes', type=int, default=30, help='modal basis size (default 30)')
    p.add_argument('--output', metavar='SENSOR[,SENSOR]',
                   help='with --speed: sensors or STATION:DIR points to report (default: the '
                        'config sensors), e.g. "spindle@start:rx"')
    p.add_argument('--at', action='append', metavar='STATION',
                   help='with --speed: unbalance station (repeat for several; default: the '
                        'unbalance lists of the config sensors)')
    p.add_argument('--me', action='append', metavar='KG*M',
                   help='unbalance m*e: kg*m or a unit string like "20 g*mm" (one per --at)')
    p.add_argument('--phase', action='append', type=float, metavar='DEG',
                   help='angle of the unbalance from +y towards +z (one per --at; default 0)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.add_argument('--plot', metavar='FILE.png', help='write the fig. 8 style plot')
    p.set_defaults(func=run)


def config_unbalances(cfg: RigConfig) -> list[Unbalance]:
    """Every distinct entry of the config sensors' ``unbalance`` lists, as Unbalance records."""
    found: dict[tuple, Unbalance] = {}
    for sensor in cfg.sensors:
        for u in sensor.unbalance:
            found.setdefault((u.at, u.me, u.phase), Unbalance(u.at, u.me, u.phase))
    return list(found.values())


def segment_records(model: RotorModel, kin: DrivelineKinematics,
                    harmonics: int) -> list[dict[str, Any]]:
    """One record per shaft: ratio extremes and eq. 4 harmonics (CLI JSON contract)."""
    records = []
    for shaft in (s.name for s in model.config.shafts):
        seg = chain_harmonics(list(kin.paths[shaft]), harmonics)[-1]
        records.append({
            'shaft': shaft, 'joints_upstream': [j.name for j in kin.paths[shaft]],
            'speed_ratio_min': seg.ratio_min, 'speed_ratio_max': seg.ratio_max,
            'mean': seg.mean,
            'harmonics': [{'order': float(o), 'cos': float(c), 'sin': float(s),
                           'amplitude': float(a)}
                          for o, c, s, a in zip(seg.orders, seg.cos, seg.sin, seg.amplitude)]})
    return records


def sweep_records(model: RotorModel, kin: DrivelineKinematics,
                  degrees: np.ndarray) -> dict[str, Any]:
    """Peak-to-peak speed fluctuation (fraction of Ω_0) of every shaft vs a common joint angle."""
    out = []
    for shaft in (s.name for s in model.config.shafts):
        path = list(kin.paths[shaft])
        values = fluctuation_sweep(path, np.radians(degrees))[:, -1] if path \
            else np.zeros(len(degrees))
        out.append({'shaft': shaft, 'peak_to_peak': values})
    return {'misalignment_deg': np.asarray(degrees), 'segments': out}


def response_records(model: RotorModel, reduced: UJointModel, speed: float,
                     outputs: Sequence[DofSpec]) -> list[dict[str, Any]]:
    """
    Order amplitudes (SI: m, rad) at ``outputs`` from the eq. 5 steady state at ``speed`` rad/s.

    ``outputs``: sensor names or STATION:DIR specs (see forced.output_matrix).
    Returns one dict {sensor (the output spec), orders: [{order, amplitude}]} per output.
    """
    if not outputs:
        return []
    rows = output_matrix(model, outputs).tocsr()
    dofs = np.unique(rows.indices)  # CSR column indices: every DOF an output reads
    _, q = reduced.response(speed, dofs=dofs)
    q = q @ rows[:, dofs].T.toarray()
    spectrum = np.fft.rfft(q, axis=0) / q.shape[0]
    records = []
    for j, name in enumerate(outputs):
        records.append({'sensor': str(name), 'orders': [
            {'order': float(o), 'amplitude': float(2 * abs(spectrum[o, j]))}
            for o in _RESPONSE_ORDERS if o < spectrum.shape[0]]})
    return records


def compute(
        args: argparse.Namespace) -> tuple[RotorModel, DrivelineKinematics, dict[str, Any]]:
    """Run the kinematics (and, with --speed, the dynamics) the arguments ask for."""
    cfg = load_config(args.config)
    outputs = split_list(args.output, '--output') if args.output else \
        [s.name for s in cfg.sensors]
    unbalances = command_unbalances(args)
    unbalances = config_unbalances(cfg) if unbalances is None else unbalances
    model = build_model(cfg, [u.station for u in unbalances] + stations_of(cfg, outputs))
    kin = driveline_kinematics(model, args.reference)
    if args.harmonics < 1:
        raise RotorModelError(f'--harmonics {args.harmonics}: must be >= 1')
    low, high, count = parse_range(args.sweep, '--sweep')
    if low < 0 or high >= 60:
        raise RotorModelError(f'--sweep {args.sweep}: angles must lie in 0 to 60 deg')
    document: dict[str, Any] = {
        'rig': model.config.rig, 'reference': kin.reference,
        'joints': [{'name': j.name, 'input_shaft': j.input_shaft,
                    'output_shaft': j.output_shaft,
                    'misalignment_deg': math.degrees(j.joint.misalignment),
                    'phase_deg': math.degrees(j.joint.phase)} for j in kin.joints],
        'segments': segment_records(model, kin, args.harmonics),
        'sweep': sweep_records(model, kin, np.linspace(low, high, count)),
    }
    if kin.joints:
        basis = modal_basis(model, max(1, args.modes))
        document['torsional_criticals'] = torsional_criticals(model, basis)
        if args.speed is not None:
            if not args.speed > 0:
                raise RotorModelError(f'--speed {args.speed}: must be a positive rpm')
            speed = args.speed / RPM_PER_RAD_S
            reduced = build_ujoint_model(
                model, basis, args.harmonics, torque=args.torque,
                unbalance=[(u.station, u.me_kg_m, u.phase_rad) for u in unbalances],
                kinematics=kin)
            fl = reduced.floquet(speed)
            document['speed_rpm'] = args.speed
            document['floquet'] = {'spectral_radius': fl.spectral_radius,
                                   'growth_rate': fl.growth_rate,
                                   'stable': fl.spectral_radius <= 1.0 + UNSTABLE_TOL}
            if not document['floquet']['stable']:
                # unstable without misalignment too: the rig's own instability, not parametric
                aligned = build_ujoint_model(model, basis, args.harmonics,
                                             kinematics=kin.with_misalignment(0.0))
                document['floquet']['aligned_unstable'] = bool(
                    aligned.floquet(speed).spectral_radius > 1.0 + UNSTABLE_TOL)
            document['unbalance'] = [{'at': u.station, 'me_kg_m': u.me_kg_m,
                                      'phase_deg': math.degrees(u.phase_rad)}
                                     for u in unbalances]
            document['response'] = response_records(model, reduced, speed, outputs)
    return model, kin, document


def _verdict(floquet: dict) -> str:
    """Return the verdict: stable, parametrically unstable, or unstable at zero misalignment."""
    if floquet['stable']:
        return 'stable'
    if floquet.get('aligned_unstable'):
        return ('UNSTABLE at 0 deg misalignment too (an instability of the rig itself, e.g. '
                'rotating damping: see ujoint-stability / campbell)')
    return 'PARAMETRICALLY UNSTABLE'


def plot_fluctuation(kin: DrivelineKinematics, document: dict[str, Any], path: str) -> None:
    """Fig. 8 style: speed ratio of each distinct shaft over one turn, and the sweep."""
    from rotor_model.plots import plt, save_figure
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7.5), dpi=110)
    theta = np.linspace(0.0, 2 * math.pi, 721)
    drawn = {}
    for seg in document['segments']:
        key = tuple(seg['joints_upstream'])
        drawn.setdefault(key, []).append(seg['shaft'])
    for key, shafts in drawn.items():
        _, ratio, _ = chain_kinematics(theta, list(kin.paths[shafts[0]]))
        top.plot(np.degrees(theta), ratio[-1], label=', '.join(shafts))
    top.set_xlabel('reference shaft angle (deg)')
    top.set_ylabel('speed ratio Ω_i / Ω_0')
    top.set_xlim(0, 360)
    top.grid(alpha=0.3)
    top.legend(fontsize=8)
    sweep = document['sweep']
    seen = set()
    for seg in sweep['segments']:
        key = tuple(next(s['joints_upstream'] for s in document['segments']
                         if s['shaft'] == seg['shaft']))
        if key in seen or not key:
            continue
        seen.add(key)
        bottom.plot(sweep['misalignment_deg'], 100 * np.asarray(seg['peak_to_peak']), 'o-',
                    ms=3, label=', '.join(drawn[key]))
    bottom.set_xlabel('U-joint misalignment angle (deg, every joint)')
    bottom.set_ylabel('speed fluctuation peak-to-peak (%)')
    bottom.grid(alpha=0.3)
    if seen:
        bottom.legend(fontsize=8)
    fig.suptitle(f'{document["rig"]}\nU-joint speed fluctuation', fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def run(args: argparse.Namespace) -> int:
    """Compute, print and plot the U-joint kinematics."""
    model, kin, document = compute(args)
    if args.plot:
        plot_fluctuation(kin, document, args.plot)
    if args.json:
        print_json(document)
        return 0
    print(f'{document["rig"]}: U-joint kinematics, reference shaft {kin.reference!r}')
    if not kin.joints:
        print('no U-joint (model: ujoint) in the config: every shaft turns uniformly')
        return 0
    print(format_table(['joint', 'input', 'output', 'angle deg', 'phase deg'], [
        [j['name'], j['input_shaft'], j['output_shaft'], f'{j["misalignment_deg"]:.3f}',
         f'{j["phase_deg"]:.1f}'] for j in document['joints']]))
    print()
    orders = [h['order'] for h in document['segments'][0]['harmonics']][:3]
    rows = []
    for seg in document['segments']:
        amps = [f'{h["amplitude"]:.3e}' for h in seg['harmonics'][:3]]
        rows.append([seg['shaft'], f'{seg["speed_ratio_min"]:.6f}',
                     f'{seg["speed_ratio_max"]:.6f}'] + amps)
    print(format_table(['shaft', 'ratio min', 'ratio max'] + [f'{o:g}X amp' for o in orders],
                       rows))
    print()
    sweep = document['sweep']
    header = ['angle deg'] + [s['shaft'] for s in sweep['segments']]
    rows = [[f'{b:.2f}'] + [f'{100 * s["peak_to_peak"][i]:.4f}' for s in sweep['segments']]
            for i, b in enumerate(sweep['misalignment_deg'])]
    print('peak-to-peak speed fluctuation (%) vs misalignment of every joint')
    print(format_table(header, rows))
    crit = document.get('torsional_criticals', [])
    if crit:
        print()
        print('torsional modes meeting U-joint orders (standstill frequencies)')
        print(format_table(['rpm', 'order', 'mode', 'Hz'], [
            [f'{c["rpm"]:.0f}', f'{c["order"]:g}X', c['mode'], f'{c["frequency_hz"]:.2f}']
            for c in crit]))
    if 'floquet' in document:
        fl = document['floquet']
        print()
        print(f'at {args.speed:g} rpm: Floquet spectral radius {fl["spectral_radius"]:.6f}, '
              f'growth rate {fl["growth_rate"]:.4g} 1/s -> '
              f'{_verdict(fl)}')
        print('unbalance (F_imb): ' + (', '.join(
            f'{u["me_kg_m"]:.3g} kg*m at {u["at"]} {u["phase_deg"]:g} deg'
            for u in document['unbalance']) or 'none (give --at/--me)'))
        if document['response']:
            print(format_table(['output'] + [f'{o}X amp (m or rad)' for o in _RESPONSE_ORDERS],
                               [[r['sensor']] + [f'{o["amplitude"]:.3e}' for o in r['orders']]
                                for r in document['response']]))
    if args.plot:
        print(f'plot written to {args.plot}')
    return 0
