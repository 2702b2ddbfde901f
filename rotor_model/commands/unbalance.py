"""
``rotor-model unbalance CONFIG --at STATION --me KG*M ... --speeds MIN:MAX:COUNT``.

Run-up prediction: synchronous response to unbalance per sensor (Bode and
polar plots), response peaks with the half-power amplification factor and
the API 684 separation margins. Without ``--at`` each sensor uses the
``unbalance`` list of its config entry.
"""
import argparse
import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from rotor_model.assembly import build_model
from rotor_model.campbell import default_speed_range
from rotor_model.commands import (
    check_work,
    finite_float,
    format_table,
    parse_range,
    print_json,
)
from rotor_model.commands.frf import split_list
from rotor_model.config import load_config, RigConfig
from rotor_model.errors import UsageError
from rotor_model.forced import response_peaks, stations_of, Unbalance, unbalance_response
from rotor_model.units import parse_quantity, RPM_PER_RAD_S


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``unbalance`` subcommand."""
    p = sub.add_parser('unbalance', help='unbalance response (run-up prediction), API 684 AF')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--at', action='append', metavar='STATION',
                   help='unbalance station, e.g. "pb@200 mm" (repeat for several)')
    p.add_argument('--me', action='append', metavar='KG*M',
                   help='unbalance m*e: kg*m or a unit string like "20 g*mm" (one per --at)')
    p.add_argument('--phase', action='append', type=finite_float, metavar='DEG',
                   help='angle of the unbalance from +y towards +z (one per --at; default 0)')
    p.add_argument('--speeds', metavar='MIN:MAX:COUNT',
                   help='reference speeds in rpm (default 1 %% to 125 %% of max operating)')
    p.add_argument('--output', metavar='SENSOR[,SENSOR]',
                   help='sensors or STATION:DIR points (default: the sensors with an '
                        'unbalance list, or with --at every y/z sensor)')
    p.add_argument('--prominence', type=finite_float, default=3.0, metavar='DB',
                   help='peak prominence threshold in dB (default 3)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.add_argument('--plot', metavar='FILE.png', help='write Bode and polar plots')
    p.set_defaults(func=run)


def command_unbalances(args: argparse.Namespace) -> Optional[list[Unbalance]]:
    """Unbalances of --at/--me/--phase, or None when --at is not given."""
    if not args.at:
        if args.me or args.phase:
            raise UsageError('--me/--phase need --at STATION')
        return None
    if not args.me or len(args.me) != len(args.at):
        raise UsageError(f'give one --me per --at ({len(args.at)} --at, '
                         f'{len(args.me or [])} --me)')
    phases = args.phase or [0.0] * len(args.at)
    if len(phases) != len(args.at):
        raise UsageError(f'give one --phase per --at or none ({len(args.at)} --at, '
                         f'{len(phases)} --phase)')
    return [Unbalance(at.strip(), parse_quantity(me, 'kg*m', '--me'), math.radians(ph))
            for at, me, ph in zip(args.at, args.me, phases)]


def speed_grid(args: argparse.Namespace, cfg: RigConfig) -> np.ndarray:
    """Return the reference speeds in rpm from --speeds or the operating range."""
    if args.speeds:
        low, high, count = parse_range(args.speeds, '--speeds')
        if low <= 0:
            raise UsageError(f'--speeds: {args.speeds!r} must start above 0 rpm')
        return np.linspace(low, high, count)
    # The range rule of the Campbell diagram (API 684's largest margin covered).
    top = default_speed_range(cfg)[0] * RPM_PER_RAD_S
    return np.linspace(0.01 * top, top, 400)


def sensor_unbalances(cfg: RigConfig, name: str) -> list[Unbalance]:
    """Return the config ``unbalance`` list of sensor ``name`` as Unbalance records."""
    for sensor in cfg.sensors:
        if sensor.name == name:
            if not sensor.unbalance:
                break
            return [Unbalance(u.at, u.me, u.phase) for u in sensor.unbalance]
    raise UsageError(
        f'--at not given and sensor {name!r} has no unbalance list in the config '
        f'(sensors[].unbalance: [{{at: STATION, me: KG*M, phase: DEG}}]); give --at/--me')


def plot_runup(speeds_rpm: np.ndarray, responses: Mapping[str, np.ndarray],
               peaks: Sequence[Mapping[str, Any]], op_rpm: Optional[tuple[float, float]],
               path: str, title: str) -> None:
    """Bode (0-pk amplitude, phase) and polar plots of {sensor: (n,) complex}, PNG."""
    from rotor_model.plots import plt, save_figure, wrapped
    fig = plt.figure(figsize=(12, 6.5))
    amp_ax = fig.add_subplot(2, 2, 1)
    pha_ax = fig.add_subplot(2, 2, 3, sharex=amp_ax)
    pol_ax = fig.add_subplot(1, 2, 2, projection='polar')
    for name, x in responses.items():
        line, = amp_ax.plot(speeds_rpm, np.abs(x) * 1e6, lw=1.4, label=name)
        pha_ax.plot(speeds_rpm, np.degrees(np.angle(x)), lw=1.0, color=line.get_color())
        pol_ax.plot(np.angle(x), np.abs(x) * 1e6, lw=1.2, color=line.get_color(), label=name)
        for p in peaks:
            if p['sensor'] == name:
                amp_ax.plot(p['rpm'], p['amplitude_0pk_m'] * 1e6, 'v', color=line.get_color())
                af = p['amplification_factor']
                amp_ax.annotate(f'{p["rpm"]:.0f} rpm\nAF {af:.1f}' if af is not None and
                                math.isfinite(af) else f'{p["rpm"]:.0f} rpm',
                                (p['rpm'], p['amplitude_0pk_m'] * 1e6), fontsize=7,
                                textcoords='offset points', xytext=(4, 4))
    if op_rpm is not None:
        for ax in (amp_ax, pha_ax):
            ax.axvspan(*op_rpm, color='0.9', zorder=0)
    amp_ax.set_ylabel('displacement 0-pk [µm]\n(pk-pk = 2 x 0-pk)')
    amp_ax.legend(fontsize=8)
    amp_ax.grid(True, alpha=0.3)
    amp_ax.set_title(wrapped(title), fontsize=10)
    pha_ax.set_ylabel('phase [deg]')
    pha_ax.set_ylim(-180, 180)
    pha_ax.set_yticks([-180, -90, 0, 90, 180])
    pha_ax.set_xlabel('speed [rpm]')
    pha_ax.grid(True, alpha=0.3)
    pol_ax.set_title('polar (0-pk µm, phase)', fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def run(args: argparse.Namespace) -> int:
    """Compute the unbalance responses, peaks and margins; print, plot."""
    cfg = load_config(args.config)
    given = command_unbalances(args)
    if args.output:
        outputs = split_list(args.output, '--output')
    elif given is None:
        outputs = [s.name for s in cfg.sensors if s.unbalance]
        if not outputs:
            raise UsageError('neither --at nor a sensor with an unbalance list in the '
                             'config; give --at STATION --me KG*M --output SENSOR')
    else:
        outputs = [s.name for s in cfg.sensors if s.direction in ('y', 'z')]
        if not outputs:
            raise UsageError('--output not given and the config has no y/z sensors')
    per_output = {name: given if given is not None else sensor_unbalances(cfg, name)
                  for name in outputs}
    stations = [u.station for us in per_output.values() for u in us]
    model = build_model(cfg, stations + stations_of(cfg, outputs))
    speeds_rpm = speed_grid(args, cfg)
    check_work('unbalance', float(speeds_rpm.size) * model.ndof * len(per_output),
               f'{speeds_rpm.size} speeds x {len(per_output)} outputs x {model.ndof} DOF')
    speeds = speeds_rpm / RPM_PER_RAD_S
    responses = {}
    for name, unbalances in per_output.items():
        responses[name] = unbalance_response(model, unbalances, speeds, [name])[:, 0]
    op = cfg.operating_range
    op_rpm = (op.min * RPM_PER_RAD_S, op.max * RPM_PER_RAD_S) if op else None
    peaks: list[dict[str, Any]] = []
    for name, x in responses.items():
        for p in response_peaks(speeds_rpm, x, op_rpm, args.prominence):
            peaks.append({'sensor': name, 'rpm': p.rpm, 'amplitude_0pk_m': p.amplitude_0pk_m,
                          'amplitude_pkpk_m': 2 * p.amplitude_0pk_m,
                          'amplification_factor': p.amplification_factor,
                          'required_margin_pct': p.required_margin_pct,
                          'actual_margin_pct': p.actual_margin_pct})
    if args.plot:
        plot_runup(speeds_rpm, responses, peaks, op_rpm, args.plot,
                   f'{cfg.rig}: unbalance response')
    if args.json:
        print_json({'speeds_rpm': speeds_rpm,
                    'responses': {n: {'amplitude_0pk_m': np.abs(x),
                                      'amplitude_pkpk_m': 2 * np.abs(x),
                                      'phase_deg': np.degrees(np.angle(x))}
                                  for n, x in responses.items()},
                    'peaks': peaks})
        return 0
    print(f'{cfg.rig}: unbalance response, {speeds_rpm.size} speeds '
          f'{speeds_rpm[0]:.0f}-{speeds_rpm[-1]:.0f} rpm; amplitudes are displacement '
          '0-peak (peak-to-peak = 2 x 0-peak)')
    for name, unbalances in per_output.items():
        text = ', '.join(f'{u.me_kg_m:.3g} kg*m at {u.station} {math.degrees(u.phase_rad):g} deg'
                         for u in unbalances)
        print(f'  {name}: {text}')
    if op_rpm:
        print(f'operating range {op_rpm[0]:.0f}-{op_rpm[1]:.0f} rpm')
    if not peaks:
        print('no response peaks in the speed range')
    else:
        rows = [[p['sensor'], f'{p["rpm"]:.0f}', f'{p["amplitude_0pk_m"] * 1e6:.3f}',
                 f'{p["amplitude_pkpk_m"] * 1e6:.3f}', _fmt(p['amplification_factor'], 1),
                 _fmt(p['required_margin_pct'], 1), _fmt(p['actual_margin_pct'], 1),
                 _verdict(p)] for p in peaks]
        print(format_table(['sensor', 'rpm', '0-pk um', 'pk-pk um', 'AF', 'req SM %',
                            'act SM %', 'API 684'], rows))
    if args.plot:
        print(f'Bode and polar plots written to {args.plot}')
    return 0


def _fmt(value, digits):
    return '-' if value is None or not math.isfinite(value) else f'{value:.{digits}f}'


def _verdict(peak):
    required, actual = peak['required_margin_pct'], peak['actual_margin_pct']
    if not (math.isfinite(required) and math.isfinite(actual)):
        return '-'
    return 'VIOLATES' if actual < required else 'ok'
