"""``rotor-model sweep CONFIG --param PATH --values 0.25:4:9 [--json] [--plot FILE.png]``."""
import numpy as np
from rotor_model import studies
from rotor_model.commands import format_table, parse_range, positive_int, print_json, \
    RPM_PER_RAD_S
from rotor_model.commands.campbell import progress_bar
from rotor_model.errors import RotorModelError


def register(sub):
    """Add the ``sweep`` subcommand."""
    p = sub.add_parser('sweep', help='natural frequencies against one parameter (figs. 16-17)')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--param', required=True,
                   help='dotted parameter path, e.g. bodies.engine_block.mounts.stiffness_scale, '
                        'couplings.c3.stiffness_scale, bearings.b9.stiffness_scale')
    p.add_argument('--values', required=True,
                   help='MIN:MAX:COUNT or a comma-separated list (SI values)')
    p.add_argument('--spacing', choices=('linear', 'log'), default='linear',
                   help='spacing of MIN:MAX:COUNT (default linear; log suits scale factors)')
    p.add_argument('--speed', type=float, default=0.0, help='reference speed, rpm (default 0)')
    p.add_argument('--count', type=positive_int, default=10,
                   help='elastic modes tracked (default 10)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.add_argument('--plot', metavar='FILE.png', help='write frequency against parameter')
    p.set_defaults(func=run)


def parse_values(text, spacing):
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


def sweep_document(result, sensitivity):
    """JSON document: tracked modes against the parameter, with dλ/dp at the config value."""
    return {
        'param': result.path, 'values': result.values,
        'speed_rpm': result.speed * RPM_PER_RAD_S,
        'modes': [{'index': j, 'family': result.family[j], 'whirl': result.whirl[j],
                   'frequency_hz': result.frequency_hz[:, j],
                   'body_share': result.body_share[:, j],
                   'change_pct': result.change_pct[j],
                   'sensitive': bool(result.sensitive()[j])}
                  for j in range(result.frequency_hz.shape[1])],
        'sensitivity': [{'mode_index': s.mode_index, 'frequency_hz': s.frequency_hz,
                         'family': s.family, 'value': s.value,
                         'dlambda_dp': [s.eigenvalue_derivative.real,
                                        s.eigenvalue_derivative.imag],
                         'df_dp_hz': s.frequency_derivative, 'normalised': s.normalised}
                        for s in sensitivity],
    }


def plot_sweep(result, path, title=''):
    """Frequency of every tracked mode against the parameter (PNG), figs. 16-17 style."""
    from rotor_model.plots import FAMILY_COLOURS, plt, save_figure, wrapped
    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    sensitive = result.sensitive()
    for j in range(result.frequency_hz.shape[1]):
        ax.plot(result.values, result.frequency_hz[:, j], '-o' if sensitive[j] else '--',
                color=FAMILY_COLOURS.get(result.family[j], 'black'), ms=3, lw=1.5)
    if np.all(result.values > 0) and result.values.max() / result.values.min() > 8:
        ax.set_xscale('log')
    handles = [plt.Line2D([], [], color=c, lw=2, label=f) for f, c in FAMILY_COLOURS.items()
               if f in result.family]
    handles += [plt.Line2D([], [], color='black', ls='-', marker='o', ms=3,
                           label=f'moves > {studies.INSENSITIVE_PCT:g} %'),
                plt.Line2D([], [], color='black', ls='--', label='insensitive')]
    ax.legend(handles=handles, fontsize=8)
    ax.set_xlabel(result.path)
    ax.set_ylabel('natural frequency (Hz)')
    ax.set_title(wrapped(f'Parameter sweep — {title}' if title else 'Parameter sweep', 100),
                 fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def run(args):
    """Sweep, print the table, optionally plot."""
    document = studies.load_document(args.config)
    values = parse_values(args.values, args.spacing)
    speed = args.speed / RPM_PER_RAD_S
    result = studies.sweep(document, args.param, values, speed, args.count,
                           progress=progress_bar('sweep'))
    _, table = studies.sensitivities(document, [args.param], speed, args.count)
    if args.plot:
        plot_sweep(result, args.plot, document.get('rig', ''))
    if args.json:
        print_json(sweep_document(result, table[args.param]))
        return 0
    print(f'{document.get("rig", args.config)}: sweep of {args.param} at {args.speed:g} rpm')
    headers = ['mode', 'family'] + [f'{v:.4g}' for v in values] + ['change %', '']
    rows = [[j, result.family[j]] + [f'{f:.1f}' for f in result.frequency_hz[:, j]]
            + [f'{result.change_pct[j]:.1f}', 'moves' if result.sensitive()[j] else
               'insensitive'] for j in range(result.frequency_hz.shape[1])]
    print(format_table(headers, rows))
    print(f'\nsensitivity at the config value {table[args.param][0].value:.6g} '
          f'(analytic, left/right eigenvectors):')
    rows = [[s.mode_index, f'{s.frequency_hz:.2f}', s.family,
             f'{s.eigenvalue_derivative.real:.4g}', f'{s.eigenvalue_derivative.imag:.4g}',
             f'{s.frequency_derivative:.4g}', f'{s.normalised:.3f}']
            for s in table[args.param]]
    print(format_table(['mode', 'Hz', 'family', 'dRe(λ)/dp', 'dIm(λ)/dp', 'df/dp Hz',
                        '(p/f) df/dp'], rows))
    if args.plot:
        print(f'sweep plot written to {args.plot}')
    return 0
