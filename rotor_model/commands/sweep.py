"""
``rotor-model sweep CONFIG --param PATH --values 0.25:4:9 [--json] [--plot FILE.png]``.

Natural frequencies against one parameter (report fig. 17-b), with optional
overlays over the swept values: FRFs at one sensor (``--frf-plot``, fig. 16)
and the shape family of one tracked mode (``--shapes-plot``, fig. 17-a).
Modes are numbered from 1 (1 = the lowest elastic mode), as in the
sensitivity table.
"""
import argparse

import numpy as np
from rotor_model import studies
from rotor_model.commands import format_table, parse_range, positive_int, print_json
from rotor_model.commands.campbell import progress_bar
from rotor_model.errors import RotorModelError
from rotor_model.units import RPM_PER_RAD_S

_FRF_POINTS = 1500


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand."""
    p = sub.add_parser('sweep', help='natural frequencies against one parameter (figs. 16-17)')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--param', required=True,
                   help='dotted parameter path, e.g. bodies.engine_block.mounts.stiffness_scale, '
                        'shafts.tele.sections.0.length; several move together as a comma list '
                        'or a pattern such as couplings.{c6,c7}.stiffness_scale')
    p.add_argument('--values', required=True,
                   help='MIN:MAX:COUNT or a comma-separated list (SI values)')
    p.add_argument('--spacing', choices=('linear', 'log'), default='linear',
                   help='spacing of MIN:MAX:COUNT (default linear; log suits scale factors)')
    p.add_argument('--speed', type=float, default=0.0, help='reference speed, rpm (default 0)')
    p.add_argument('--count', type=positive_int, default=10,
                   help='elastic modes tracked (default 10)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.add_argument('--plot', metavar='FILE.png', help='write frequency against parameter')
    p.add_argument('--frf-plot', metavar='FILE.png',
                   help='write the FRFs of every swept value overlaid (needs --input, --output)')
    p.add_argument('--input', metavar='STATION:DIR',
                   help='FRF excitation point, e.g. "engine_block:z" or a sensor')
    p.add_argument('--output', metavar='SENSOR', help='FRF response sensor or STATION:DIR')
    p.add_argument('--freqs', default='1:300:1500', metavar='MIN:MAX:COUNT',
                   help='FRF frequencies in Hz (default 1:300:1500)')
    p.add_argument('--shapes-plot', metavar='FILE.png',
                   help='write the shapes of one tracked mode for every swept value')
    p.add_argument('--shape-mode', type=positive_int, default=1,
                   help='tracked mode (numbered from 1) drawn by --shapes-plot (default 1)')
    p.add_argument('--quiet', action='store_true', help='no progress bar on stderr')
    p.set_defaults(func=run)


def parse_values(text: str, spacing: str) -> np.ndarray:
    """Parameter values from MIN:MAX:COUNT (linear or log spacing) or a comma list."""
    if ':' in text:
        low, high, count = parse_range(text, '--values')
        if spacing == 'log':
            if low <= 0:
                raise RotorModelError(f'--values: {text!r} needs MIN > 0 for --spacing log')
            return np.geomspace(low, high, count)
        return np.linspace(low, high, count)
    try:
        values = np.array([float(v) for v in text.split(',') if v.strip()])
    except ValueError:
        raise RotorModelError(f'--values: {text!r} is neither MIN:MAX:COUNT nor a list of '
                              f'numbers') from None
    if values.size < 2:
        raise RotorModelError(f'--values: {text!r} needs at least two values')
    return values


def sweep_document(result: studies.SweepResult, sensitivity: list) -> dict:
    """JSON document: tracked modes (from 1) against the parameter, dλ/dp at the config value."""
    return {
        'param': result.path, 'paths': studies.expand_parameter(result.path),
        'values': result.values, 'speed_rpm': result.speed * RPM_PER_RAD_S,
        'tracking': 'common stations' if result.common_stations else 'DOF vectors',
        'modes': [{'mode': j + 1, 'family': result.family[j], 'whirl': result.whirl[j],
                   'frequency_hz': result.frequency_hz[:, j],
                   'body_share': result.body_share[:, j],
                   'change_pct': result.change_pct[j],
                   'sensitive': bool(result.sensitive()[j])}
                  for j in range(result.frequency_hz.shape[1])],
        'sensitivity': [{'mode': j + 1, 'frequency_hz': s.frequency_hz,
                         'family': s.family, 'value': s.value,
                         'dlambda_dp': [s.eigenvalue_derivative.real,
                                        s.eigenvalue_derivative.imag],
                         'df_dp_hz': s.frequency_derivative, 'normalised': s.normalised}
                        for j, s in enumerate(sensitivity)],
    }


def _value_colours(result):
    """(colormap, norm) mapping the swept values to colours (log norm for wide ranges)."""
    from matplotlib.colors import LogNorm, Normalize
    from rotor_model.plots import plt
    values = result.values
    wide = np.all(values > 0) and values.max() / values.min() > 8
    norm = (LogNorm if wide else Normalize)(values.min(), values.max())
    return plt.get_cmap('viridis'), norm


def _colour_bar(fig, ax, result, cmap, norm):
    from matplotlib.cm import ScalarMappable
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, pad=0.02)
    bar.set_label(result.path)


def plot_sweep(result: studies.SweepResult, path: str, title: str = '') -> None:
    """Frequency of every tracked mode against the parameter (PNG), fig. 17-b style."""
    from rotor_model.plots import FAMILY_COLOURS, plt, save_figure, wrapped
    fig, ax = plt.subplots(figsize=(9, 5.5), dpi=110)
    sensitive = result.sensitive()
    for j in range(result.frequency_hz.shape[1]):
        ax.plot(result.values, result.frequency_hz[:, j], '-o' if sensitive[j] else '--',
                color=FAMILY_COLOURS.get(result.family[j], 'black'), ms=3, lw=1.5)
        ax.annotate(f'{j + 1}', (result.values[-1], result.frequency_hz[-1, j]), fontsize=7,
                    xytext=(3, 0), textcoords='offset points', va='center')
    if np.all(result.values > 0) and result.values.max() / result.values.min() > 8:
        ax.set_xscale('log')
    handles = [plt.Line2D([], [], color=c, lw=2, label=f) for f, c in FAMILY_COLOURS.items()
               if f in result.family]
    handles += [plt.Line2D([], [], color='black', ls='-', marker='o', ms=3,
                           label=f'moves > {studies.INSENSITIVE_PCT:g} %'),
                plt.Line2D([], [], color='black', ls='--', label='insensitive')]
    ax.legend(handles=handles, fontsize=8, loc='upper left', bbox_to_anchor=(1.02, 1.0))
    ax.set_xlabel(f'{result.path} (SI)')
    ax.set_ylabel('natural frequency (Hz)')
    heading = f'Parameter sweep at {result.speed * RPM_PER_RAD_S:g} rpm, modes numbered from 1'
    ax.set_title(wrapped(f'{heading} — {title}' if title else heading, 100), fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def sweep_frfs(result: studies.SweepResult, input_spec: str, output_spec: str,
               freq_hz: np.ndarray, kind: str = 'receptance') -> np.ndarray:
    """Complex FRFs (n_values, n_freq) from ``input_spec`` to ``output_spec`` per swept model."""
    from rotor_model.forced import frf
    return np.array([frf(model, input_spec, [output_spec], freq_hz, result.speed, kind)[:, 0]
                     for model in result.models])


def plot_sweep_frf(result: studies.SweepResult, input_spec: str, output_spec: str,
                   freq_hz: np.ndarray, path: str, title: str = '') -> None:
    """Receptance magnitude at ``output_spec`` for every swept value, by colour (fig. 16)."""
    from rotor_model.forced import FRF_UNITS
    from rotor_model.plots import plt, save_figure, wrapped
    responses = sweep_frfs(result, input_spec, output_spec, freq_hz)
    if not np.any(responses):
        raise RotorModelError(f'--output {output_spec}: does not respond to --input '
                              f'{input_spec} at any swept value (another plane?); pick a '
                              f'sensor that moves with the excitation')
    cmap, norm = _value_colours(result)
    fig, ax = plt.subplots(figsize=(9, 5.5), dpi=110)
    for value, h in zip(result.values, responses):
        ax.semilogy(freq_hz, np.abs(h), color=cmap(norm(value)), lw=1.2)
    _colour_bar(fig, ax, result, cmap, norm)
    ax.set_xlim(freq_hz[0], freq_hz[-1])
    ax.set_xlabel('frequency (Hz)')
    ax.set_ylabel(f'|receptance| {output_spec} / {input_spec} ({FRF_UNITS["receptance"]})')
    heading = (f'FRF against {result.path} at {result.speed * RPM_PER_RAD_S:g} rpm')
    ax.set_title(wrapped(f'{heading} — {title}' if title else heading, 100), fontsize=9)
    ax.grid(True, which='both', alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def _curve(lines, key):
    """Concatenated (x, values) of one shape_lines component over all shafts."""
    x = np.concatenate([s['x'] for s in lines['shafts'].values()])
    y = np.concatenate([s[key] for s in lines['shafts'].values()])
    return x, y


def plot_shape_family(result: studies.SweepResult, track: int, path: str,
                      title: str = '') -> None:
    """
    Shapes of tracked mode ``track`` (0-based) for every swept value (fig. 17-a), PNG.

    Lateral y and z planes and torsion along the driveline, coloured by
    value; each shape's sign is chosen to agree with the previous value's
    so the family reads as one mode changing.
    """
    from rotor_model.plots import plt, save_figure, wrapped
    from rotor_model.shape_plot import shape_lines, TORSION_RADIUS
    if not 0 <= track < result.frequency_hz.shape[1]:
        raise RotorModelError(f'--shape-mode: {track + 1} is outside the tracked modes '
                              f'1..{result.frequency_hz.shape[1]}')
    cmap, norm = _value_colours(result)
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), dpi=100, sharex=True,
                             layout='constrained')
    previous = None
    for value, model, row in zip(result.values, result.models, result.tracked):
        lines = shape_lines(model, row[track])
        x, flat = _curve(lines, 'v')
        flat = np.concatenate([flat, _curve(lines, 'w')[1], _curve(lines, 'phi')[1]])
        sign = 1.0
        if previous is not None:
            px, pflat = previous
            # Compare on the previous mesh's stations: the x positions may differ.
            order = np.argsort(x, kind='stable')
            mine = np.concatenate([np.interp(px, x[order], part[order])
                                   for part in np.split(flat, 3)])
            sign = -1.0 if np.dot(mine, pflat) < 0 else 1.0
        previous = (x, sign * flat)
        colour = cmap(norm(value))
        for ax, key in zip(axes, ('v', 'w', 'phi')):
            for s in lines['shafts'].values():
                ax.plot(s['x'], sign * s[key], color=colour, lw=1.3)
        for b in lines['bodies'].values():
            for ax, key in zip(axes[:2], ('v', 'w')):
                ax.plot(b['x'], sign * b[key], color=colour, lw=4, alpha=0.5)
    for ax, label in zip(axes, ('lateral y', 'lateral z', f'torsion (rim at '
                                f'{TORSION_RADIUS * 1e3:.0f} mm)')):
        ax.axhline(0.0, color='grey', lw=0.6)
        ax.set_ylim(-1.15, 1.15)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    _colour_bar(fig, list(axes), result, cmap, norm)
    axes[-1].set_xlabel('axial position x (m); bold: engine block')
    freqs = result.frequency_hz[:, track]
    heading = (f'Mode {track + 1} ({result.family[track]}, {freqs.min():.1f}-{freqs.max():.1f} '
               f'Hz) against {result.path}')
    fig.suptitle(wrapped(f'{heading} — {title}' if title else heading, 100), fontsize=10)
    save_figure(fig, path)


def _frf_request(args):
    if not args.frf_plot:
        return None
    if not args.input or not args.output:
        raise RotorModelError('--frf-plot: needs --input STATION:DIR and --output SENSOR')
    low, high, count = parse_range(args.freqs, '--freqs')
    if low < 0:
        raise RotorModelError(f'--freqs: {args.freqs!r} must start at >= 0 Hz')
    return np.linspace(low, high, count)


def run(args: argparse.Namespace) -> int:
    """Sweep, print the table, optionally plot."""
    from rotor_model.forced import stations_of
    from rotor_model.modal import modes
    document = studies.load_document(args.config)
    values = parse_values(args.values, args.spacing)
    freq_hz = _frf_request(args)
    speed = args.speed / RPM_PER_RAD_S
    stations: list[str] = []
    if freq_hz is not None:
        stations = stations_of(studies.load_config(document), [args.input, args.output])
    result = studies.sweep(document, args.param, values, speed, args.count,
                           progress=None if args.quiet else progress_bar('sweep'),
                           stations=stations)
    model = studies.build(document)
    found = [m for m in modes(model, speed, args.count + 6) if not m.is_rigid][:args.count]
    _, table = studies.sensitivities(document, [args.param], speed, model=model, found=found)
    title = document.get('rig', '')
    written = []
    if args.plot:
        plot_sweep(result, args.plot, title)
        written.append(('sweep plot', args.plot))
    if freq_hz is not None:
        plot_sweep_frf(result, args.input, args.output, freq_hz, args.frf_plot, title)
        written.append(('FRF overlay', args.frf_plot))
    if args.shapes_plot:
        plot_shape_family(result, args.shape_mode - 1, args.shapes_plot, title)
        written.append(('shape family', args.shapes_plot))
    if args.json:
        print_json(sweep_document(result, table[args.param]))
        return 0
    print(f'{document.get("rig", args.config)}: sweep of {args.param} at {args.speed:g} rpm')
    if result.common_stations:
        print('the mesh changes between values: modes tracked by MAC on shapes interpolated '
              'at common stations')
    headers = ['mode', 'family'] + [f'{v:.4g}' for v in values] + ['change %', '']
    rows = [[j + 1, result.family[j]] + [f'{f:.1f}' for f in result.frequency_hz[:, j]]
            + [f'{result.change_pct[j]:.1f}', 'moves' if result.sensitive()[j] else
               'insensitive'] for j in range(result.frequency_hz.shape[1])]
    print(format_table(headers, rows))
    print(f'\nsensitivity at the config value {table[args.param][0].value:.6g} '
          f'(analytic, left/right eigenvectors; elastic modes from 1 by frequency):')
    rows = [[j + 1, f'{s.frequency_hz:.2f}', s.family,
             f'{s.eigenvalue_derivative.real:.4g}', f'{s.eigenvalue_derivative.imag:.4g}',
             f'{s.frequency_derivative:.4g}', f'{s.normalised:.3f}']
            for j, s in enumerate(table[args.param])]
    print(format_table(['mode', 'Hz', 'family', 'dRe(λ)/dp', 'dIm(λ)/dp', 'df/dp Hz',
                        '(p/f) df/dp'], rows))
    for what, where in written:
        print(f'{what} written to {where}')
    return 0
