"""``rotor-model calibrate CONFIG --measured FREQS.yaml --params P1,P2 [--bounds LO:HI]``."""
import argparse
from collections.abc import Sequence
import io
import pathlib

from rotor_model import studies
from rotor_model.commands import format_table, print_json
from rotor_model.errors import RotorModelError
from rotor_model.units import RPM_PER_RAD_S


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``calibrate`` subcommand."""
    p = sub.add_parser('calibrate', help='fit uncertain stiffnesses to measured frequencies')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--measured', required=True,
                   help='YAML {speed_rpm?, measured: [{frequency_hz, family?}]} '
                        '(e.g. from rotor-model correlate)')
    p.add_argument('--params', required=True,
                   help='comma-separated parameter paths, e.g. '
                        'bodies.engine_block.mounts.stiffness_scale,couplings.c6.stiffness_scale')
    p.add_argument('--bounds', default='0.1:10',
                   help='LO:HI as factors of each start value (default 0.1:10)')
    p.add_argument('--output', help='updated config (default CONFIG_calibrated.yaml)')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def parse_bounds(text: str, starts: Sequence[float],
                 paths: Sequence[str]) -> list[tuple[float, float]]:
    """Absolute (low, high) per parameter from factor bounds LO:HI of each start value."""
    try:
        low, high = (float(v) for v in text.split(':'))
    except ValueError:
        raise RotorModelError(f'--bounds: {text!r} is not LO:HI (e.g. 0.1:10)') from None
    if not 0 < low < 1 < high:
        raise RotorModelError(f'--bounds: {text!r} needs 0 < LO < 1 < HI (factors of the start '
                              f'value)')
    bounds = []
    for path, start in zip(paths, starts):
        if start <= 0:
            raise RotorModelError(f'--params: {path} starts at {start:g}; factor bounds need a '
                                  f'positive start value')
        bounds.append((low * start, high * start))
    return bounds


def write_calibrated(source: pathlib.Path, output: str, values: dict, note: str) -> None:
    """
    Write ``source`` with the fitted parameter ``values`` (path -> SI) to ``output``.

    A round trip through ruamel.yaml: the user's comments, key order and
    layout are kept; only the fitted fields change, and ``note`` becomes a
    comment line at the top.
    """
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError
    rt = YAML()
    rt.preserve_quotes = True
    rt.width = 4096   # never re-wrap the user's flow mappings
    rt.indent(mapping=2, sequence=4, offset=2)
    try:
        document = rt.load(source.read_text(encoding='utf-8'))
    except (OSError, YAMLError) as err:
        raise RotorModelError(f'{source}: cannot re-read the config to update it ({err})') \
            from None
    for path, value in values.items():
        document = studies.set_parameter(document, path, float(value))
    text = io.StringIO()
    rt.dump(document, text)
    try:
        pathlib.Path(output).write_text(f'# {note}\n' + text.getvalue(), encoding='utf-8')
    except OSError as err:
        raise RotorModelError(f'{output}: cannot write the config ({err.strerror})') from None


def run(args: argparse.Namespace) -> int:
    """Calibrate, write the updated config, print before/after."""
    document = studies.load_document(args.config)
    measured, speed = studies.load_measured(args.measured)
    paths = [p.strip() for p in args.params.split(',') if p.strip()]
    if not paths:
        raise RotorModelError('--params: give at least one parameter path')
    starts = [studies.get_parameter(document, p) for p in paths]
    result = studies.calibrate(document, measured, paths, parse_bounds(args.bounds, starts,
                                                                       paths), speed)
    source = pathlib.Path(args.config)
    output = args.output or str(source.with_name(source.stem + '_calibrated.yaml'))
    summary = ', '.join(f'{p} = {result.after[p]:.6g}' for p in paths)
    write_calibrated(source, output, {p: result.after[p] for p in paths},
                     f'calibrated by rotor-model calibrate from {source.name} against '
                     f'{pathlib.Path(args.measured).name}: {summary}')
    if args.json:
        print_json({'speed_rpm': speed * RPM_PER_RAD_S, 'output': output,
                    'params': [{'path': p, 'before': result.before[p], 'after': result.after[p]}
                               for p in paths],
                    'modes': result.rows, 'evaluations': result.iterations})
        return 0
    print(f'{document.get("rig", args.config)}: calibration at {speed * RPM_PER_RAD_S:g} rpm, '
          f'{result.iterations} model evaluations')
    print(format_table(['parameter', 'before', 'after'],
                       [[p, f'{result.before[p]:.6g}', f'{result.after[p]:.6g}'] for p in paths]))
    print()
    rows = [[f'{r["measured_hz"]:.2f}', r['family'], f'{r["before_hz"]:.2f}',
             f'{r["before_error_pct"]:+.2f}', f'{r["after_hz"]:.2f}',
             f'{r["after_error_pct"]:+.2f}'] for r in result.rows]
    print(format_table(['measured Hz', 'family', 'before Hz', 'err %', 'after Hz', 'err %'],
                       rows))
    print(f'updated config written to {output}')
    return 0
