"""
``rotor-model correlate CONFIG --measured FILE --input STATION:DIR --output SENSOR[,...]``.

Prints the measured-peak/model-mode table with frequency errors and FRAC,
writes the fig. 15 style overlay plot, and optionally the measured peak
frequencies as YAML for ``rotor-model calibrate --measured``.
"""
import argparse
from pathlib import Path

import numpy as np
from rotor_model.commands import print_json
from rotor_model.commands.frf import model_for, split_list
from rotor_model.correlation import correlate, format_table, measured_peaks_document, plot_overlay
from rotor_model.errors import RotorModelError
from rotor_model.measured import load_measured, select
from rotor_model.units import RPM_PER_RAD_S
import yaml


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``correlate`` subcommand."""
    p = sub.add_parser('correlate', help='measured vs computed FRFs: peaks, errors, FRAC')
    p.add_argument('config', help='rig YAML file')
    p.add_argument('--measured', required=True, metavar='FILE',
                   help='measured FRFs: .uff/.unv (dataset 58) or .csv')
    p.add_argument('--input', required=True, metavar='STATION:DIR',
                   help='where the hammer struck, e.g. "engine_block:y" or "pb@30 mm:y"')
    p.add_argument('--output', required=True, metavar='SENSOR[,SENSOR]',
                   help='sensors (or STATION:DIR points) the measured FRFs belong to')
    p.add_argument('--measured-label', metavar='LABEL[,LABEL]',
                   help='labels of those FRFs in the file, if they differ from --output')
    p.add_argument('--speed', type=float, default=0.0, metavar='RPM',
                   help='running speed during the test (default 0)')
    p.add_argument('--band', metavar='MIN:MAX', help='frequency band in Hz to correlate')
    p.add_argument('--prominence', type=float, default=6.0, metavar='DB',
                   help='peak prominence threshold in dB (default 6)')
    p.add_argument('--floor', type=float, default=40.0, metavar='DB',
                   help='ignore peaks this far below the FRF maximum (default 40 dB)')
    p.add_argument('--max-error', type=float, default=15.0, metavar='PCT',
                   help='largest measured/model frequency error to pair (default 15 %%)')
    p.add_argument('--plot', metavar='FILE.png',
                   help='overlay plot (default: MEASURED_correlation.png next to the measured '
                        'file)')
    p.add_argument('--no-plot', action='store_true', help='write no overlay plot')
    p.add_argument('--peaks-yaml', metavar='FILE',
                   help='write the measured peak frequencies for rotor-model calibrate')
    p.add_argument('--json', action='store_true', help='print one JSON document')
    p.set_defaults(func=run)


def parse_band(text: str) -> tuple[float, float]:
    """``MIN:MAX`` in Hz -> (min, max)."""
    try:
        low, high = (float(v) for v in text.split(':'))
    except ValueError:
        raise RotorModelError(f'--band: {text!r} is not MIN:MAX in Hz (e.g. 5:400)') from None
    if not 0 <= low < high:
        raise RotorModelError(f'--band: {text!r} needs 0 <= MIN < MAX')
    return low, high


def run(args: argparse.Namespace) -> int:
    """Correlate, print the table, write plot and peak file."""
    outputs = split_list(args.output, '--output')
    labels = split_list(args.measured_label, '--measured-label') if args.measured_label \
        else outputs
    if len(labels) != len(outputs):
        raise RotorModelError(f'--measured-label: {len(labels)} labels for {len(outputs)} '
                              'outputs; give one per output, in order')
    measured = select(load_measured(args.measured), labels)
    model = model_for(args.config, [args.input] + outputs)
    result = correlate(model, measured, args.input, outputs, args.speed / RPM_PER_RAD_S,
                       args.prominence, args.floor, args.max_error,
                       parse_band(args.band) if args.band else None)
    if args.no_plot:
        args.plot = None
    elif not args.plot:
        measured_file = Path(args.measured)
        args.plot = str(measured_file.with_name(measured_file.stem + '_correlation.png'))
    if args.plot:
        plot_overlay(result, args.plot)
    document = measured_peaks_document(result, str(args.measured))
    if args.peaks_yaml:
        with open(args.peaks_yaml, 'w', encoding='utf-8') as fh:
            yaml.safe_dump(document, fh, sort_keys=False)
    if args.json:
        print_json(result.as_dict())
        return 0
    grid = result.frequency_hz[outputs[0]]
    print(f'{model.config.rig}: {result.kind} from {args.input}, measured {args.measured} '
          f'({np.size(grid)} points {grid[0]:g}-{grid[-1]:g} Hz) at {args.speed:g} rpm')
    print(format_table(result))
    for path, what in ((args.plot, 'overlay plot'), (args.peaks_yaml, 'measured peaks')):
        if path:
            print(f'{what} written to {path}')
    return 0
