"""
``rotor-model frf CONFIG --input STATION:DIR --output SENSOR[,SENSOR] ...``.

Frequency response functions at a fixed running speed; the excitation
frequency grid and the speed are independent inputs.
"""
import argparse
from typing import Iterable, Mapping

import numpy as np
from rotor_model.assembly import build_model, RotorModel
from rotor_model.commands import (
    check_work,
    format_table,
    parse_range,
    print_json,
    speed_rpm,
)
from rotor_model.commands.campbell import progress_bar
from rotor_model.config import ConfigSource, load_config
from rotor_model.errors import echo, InputFileError, UsageError
from rotor_model.forced import DofSpec, frf, FRF_KINDS, FRF_UNITS, pick_peaks, stations_of
from rotor_model.measured import MeasuredFRF, write_csv
from rotor_model.units import RPM_PER_RAD_S

# Frequencies per progress step of a long grid (about 0.1 s each on the example rig).
FRF_BLOCK = 200


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``frf`` subcommand."""
    p = sub.add_parser('frf', help='frequency response functions (receptance/mobility/...)')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--input', required=True, metavar='STATION:DIR',
                   help='excitation point, e.g. "pb@30 mm:y" or "engine_block:z" (or a sensor)')
    p.add_argument('--output', required=True, metavar='SENSOR[,SENSOR]',
                   help='comma-separated sensors or STATION:DIR points')
    p.add_argument('--freqs', default='1:500:2000', metavar='MIN:MAX:COUNT',
                   help='excitation frequencies in Hz (default 1:500:2000)')
    p.add_argument('--speed', type=speed_rpm, default=0.0, metavar='RPM',
                   help='running speed of the reference shaft (default 0: hammer test)')
    p.add_argument('--kind', choices=FRF_KINDS, default='receptance')
    out = p.add_mutually_exclusive_group()
    out.add_argument('--json', action='store_true', help='print one JSON document (SI)')
    out.add_argument('--csv', metavar='FILE', help='write the FRFs as CSV (SI)')
    p.add_argument('--plot', metavar='FILE.png', help='write a Bode plot')
    p.add_argument('--quiet', action='store_true',
                   help='no progress bar on stderr (it is off anyway when stderr is not a '
                        'terminal)')
    p.set_defaults(func=run)


def split_list(text: str, name: str) -> list[str]:
    """Split a comma-separated option into stripped non-empty items."""
    items = [t.strip() for t in text.split(',') if t.strip()]
    if not items:
        raise UsageError(f'{name}: {echo(text)} names nothing')
    return items


def model_for(config_path: ConfigSource, specs: Iterable[DofSpec]) -> RotorModel:
    """Load a config and build its model with the stations of ``specs`` as nodes."""
    cfg = load_config(config_path)
    return build_model(cfg, stations_of(cfg, specs))


def plot_bode(freq_hz: np.ndarray, responses: Mapping[str, np.ndarray], kind: str, path: str,
              title: str) -> None:
    """Magnitude (log) and phase against frequency of complex FRFs {label: (n,)}, PNG."""
    from rotor_model.plots import plt, save_figure, wrapped
    fig, (mag, pha) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                   gridspec_kw={'height_ratios': [3, 1]})
    for label, h in responses.items():
        mag.semilogy(freq_hz, np.abs(h), lw=1.3, label=label)
        pha.plot(freq_hz, np.degrees(np.angle(h)), lw=1.0)
    mag.set_ylabel(f'|{kind}| [{FRF_UNITS[kind]}]')
    mag.grid(True, which='both', alpha=0.3)
    mag.legend(fontsize=8)
    mag.set_title(wrapped(title), fontsize=10)
    pha.set_ylim(-180, 180)
    pha.set_yticks([-180, -90, 0, 90, 180])
    pha.set_ylabel('phase [deg]')
    pha.set_xlabel('frequency [Hz]')
    pha.grid(True, alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def run(args: argparse.Namespace) -> int:
    """Compute the FRFs and print, write or plot them."""
    outputs = split_list(args.output, '--output')
    low, high, count = parse_range(args.freqs, '--freqs')
    if low < 0:
        raise UsageError(f'--freqs: {args.freqs!r} must start at >= 0 Hz')
    model = model_for(args.config, [args.input] + outputs)
    check_work('frf', float(count) * model.ndof, f'{count} frequencies x {model.ndof} DOF')
    freq_hz = np.linspace(low, high, count)
    # In blocks of frequencies (each is its own solve, so the result is the same) to show
    # progress on a long grid; the bar is drawn only on a terminal, never with --quiet.
    show = None if args.quiet else progress_bar('frf')
    blocks = np.array_split(freq_hz, max(1, count // FRF_BLOCK)) if show else [freq_hz]
    parts = []
    for block in blocks:
        parts.append(frf(model, args.input, outputs, block, args.speed / RPM_PER_RAD_S,
                         args.kind))
        if show:
            show(len(parts), len(blocks))
    H = np.concatenate(parts)
    responses = {name: H[:, j] for j, name in enumerate(outputs)}
    if args.plot:
        plot_bode(freq_hz, responses, args.kind, args.plot,
                  f'{model.config.rig}: {args.kind} from {args.input} at {args.speed:g} rpm')
    if args.json:
        print_json({'speed_rpm': args.speed, 'kind': args.kind, 'frequency_hz': freq_hz,
                    'outputs': {n: {'real': h.real, 'imag': h.imag}
                                for n, h in responses.items()}})
        return 0
    if args.csv:
        try:
            write_csv(args.csv, [MeasuredFRF(freq_hz, h, args.kind, n, args.input, '')
                                 for n, h in responses.items()])
        except OSError as err:
            raise InputFileError(f'--csv: cannot write {args.csv!r} ({err.strerror})') from None
    unit = FRF_UNITS[args.kind]
    print(f'{model.config.rig}: {args.kind} ({unit}) from {args.input}, {count} frequencies '
          f'{low:g}-{high:g} Hz at {args.speed:g} rpm')
    rows = []
    for name, h in responses.items():
        peaks, idx = pick_peaks(freq_hz, h)
        rows += [[name, f'{f:.2f}', f'{abs(h[i]):.4g}', f'{np.degrees(np.angle(h[i])):.1f}']
                 for f, i in zip(peaks, idx)]
    if rows:
        print(format_table(['output', 'peak Hz', f'|H| {unit}', 'phase deg'], rows))
    else:
        print('no resonance peaks in the band')
    for path, what in ((args.csv, 'CSV'), (args.plot, 'plot')):
        if path:
            print(f'{what} written to {path}')
    return 0
