"""Subcommands of the ``rotor-model`` CLI and the helpers they share."""
import argparse
import json
import math
import sys

import numpy as np

from rotor_model.assembly import build_model
from rotor_model.config import load_config
from rotor_model.errors import RotorModelError

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def load_model(path, extra_stations=()):
    """Load a rig config file and assemble it."""
    return build_model(load_config(path), extra_stations)


def positive_int(text):
    """Argparse type: an integer >= 1 (a mode count, say)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'{value} must be at least 1')
    return value


def parse_range(text, name):
    """Parse ``MIN:MAX:COUNT`` into (min, max, count); errors name the option."""
    parts = text.split(':')
    try:
        if len(parts) != 3:
            raise ValueError
        low, high, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise RotorModelError(f'{name}: {text!r} is not MIN:MAX:COUNT (e.g. 0:6000:41)') \
            from None
    if count < 2 or high <= low:
        raise RotorModelError(f'{name}: {text!r} needs MAX > MIN and COUNT >= 2')
    return low, high, count


def parse_floats(text, name):
    """Parse a comma-separated list of positive floats."""
    try:
        values = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise RotorModelError(f'{name}: {text!r} is not a comma-separated list of numbers') \
            from None
    if not values or any(v <= 0 for v in values):
        raise RotorModelError(f'{name}: {text!r} must list positive numbers')
    return values


def _clean(value):
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_clean(v) for v in value]
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def print_json(document):
    """Print one JSON document on stdout (non-finite numbers become null)."""
    json.dump(_clean(document), sys.stdout, indent=1)
    sys.stdout.write('\n')


def mode_record(mode):
    """JSON record of a Mode (CLI contract)."""
    return {'index': mode.index, 'frequency_hz': mode.frequency_hz,
            'damping_ratio': mode.damping_ratio, 'log_dec': mode.log_dec,
            'whirl': mode.whirl, 'family': mode.family}


def format_table(headers, rows):
    """Plain-text table with right-aligned columns."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ['  '.join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def fmt_af(value):
    """Amplification factor for people: 'inf' when undamped."""
    return 'undamped' if not math.isfinite(value) else f'{value:.1f}'
