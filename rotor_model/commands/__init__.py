"""
Subcommands of the ``rotor-model`` CLI and the helpers they share.

The bounds every command inherits live here: counts and grids
(:func:`positive_int`, :func:`parse_range`), the number of modes a model
can give (:func:`check_mode_count`) and the work a request may cost
(:func:`check_work`), all checked before memory or time is committed.
"""
import argparse
import json
import math
import sys
from typing import Any, Iterable, Sequence

import numpy as np
from rotor_model.assembly import build_model, RotorModel
from rotor_model.config import ConfigSource, load_config
from rotor_model.errors import echo, RotorModelError, UsageError, WorkLimitError
from rotor_model.results import Mode
from rotor_model.units import parse_quantity

MAX_COUNT = 10_000          # any count option (modes, values)
MAX_GRID_POINTS = 100_000   # COUNT of a MIN:MAX:COUNT grid
# Work of one request in DOF x solves: an eigen-solve costs DOF x modes sought, one FRF or
# forced-response frequency costs DOF. 1e7 is about 30 s on a desktop (the Campbell
# bench: 582 DOF x 16 modes x 50 speeds = 4.7e5 in 1.1 s; the FRF bench: 582 x 201 in 0.3 s).
WORK_LIMIT = 1e7


def load_model(path: ConfigSource, extra_stations: Iterable[str] = ()) -> RotorModel:
    """Load a rig config file and assemble it."""
    return build_model(load_config(path), extra_stations)


def positive_int(text: str) -> int:
    """Argparse type: a whole number from 1 to MAX_COUNT (a mode count, say)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{echo(text)} is not a whole number') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'{value} must be at least 1')
    if value > MAX_COUNT:
        raise argparse.ArgumentTypeError(f'{value} is above the limit of {MAX_COUNT}')
    return value


def finite_float(text: str) -> float:
    """Argparse type: a finite number (a speed in rpm, a phase in deg, a level in dB)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{echo(text)} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{echo(text)} is not a finite number')
    return value


def speed_rpm(text: str) -> float:
    """Argparse type: a running speed in rpm ('3000', '3000 rpm', '50 Hz'), finite, plausible."""
    try:
        return parse_quantity(text, 'rpm', 'speed')
    except RotorModelError as err:
        raise argparse.ArgumentTypeError(str(err).split(': ', 1)[1]) from None


def parse_range(text: str, name: str) -> tuple[float, float, int]:
    """
    Parse ``MIN:MAX:COUNT`` into (min, max, count); errors name the option.

    MIN and MAX are finite numbers with MAX > MIN; 2 <= COUNT <= MAX_GRID_POINTS.
    """
    parts = text.split(':')
    try:
        if len(parts) != 3:
            raise ValueError
        low, high, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise UsageError(f'{name}: {echo(text)} is not MIN:MAX:COUNT (e.g. 0:6000:41)') \
            from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise UsageError(f'{name}: {echo(text)} needs finite MIN and MAX')
    if count < 2 or high <= low:
        raise UsageError(f'{name}: {echo(text)} needs MAX > MIN and COUNT >= 2')
    if count > MAX_GRID_POINTS:
        raise UsageError(f'{name}: COUNT {count} is above the limit of {MAX_GRID_POINTS} '
                         'points')
    return low, high, count


def parse_floats(text: str, name: str) -> list[float]:
    """Parse a comma-separated list of positive finite floats (at most MAX_COUNT)."""
    try:
        values = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise UsageError(f'{name}: {echo(text)} is not a comma-separated list of numbers') \
            from None
    if not values or any(not (0 < v < math.inf) for v in values):
        raise UsageError(f'{name}: {echo(text)} must list positive finite numbers')
    if len(values) > MAX_COUNT:
        raise UsageError(f'{name}: {len(values)} values are above the limit of {MAX_COUNT}')
    return values


def check_mode_count(model: RotorModel, count: int, option: str = '--count') -> None:
    """
    Refuse more modes than ``model`` can give meaningfully: at most half its DOF.

    The upper half of a finite-element spectrum is discretisation artefact,
    and the sparse eigen-solver needs room above the modes it is asked for.
    Raises :class:`UsageError` naming ``option``.
    """
    limit = max(1, model.ndof // 2)
    if count > limit:
        raise UsageError(f'{option}: {count} modes asked of a {model.ndof}-DOF model; at most '
                         f'{limit} (half the DOF) are meaningful: refine the mesh (elements) '
                         'or ask for fewer')


def check_eigen_request(what: str, model: RotorModel, count: int, n_speeds: int = 1) -> None:
    """
    Refuse, before solving, ``count`` modes at ``n_speeds`` speeds that ``model`` cannot give.

    Combines :func:`check_mode_count` (``--count``) and :func:`check_work`
    (each speed costs DOF x (count + the tracking margin) units).
    """
    from rotor_model.campbell import _MARGIN_MODES  # the solver's own margin, one place
    check_mode_count(model, count)
    sought = count + _MARGIN_MODES
    check_work(what, float(n_speeds) * model.ndof * sought,
               f'{n_speeds} speeds x {sought} modes x {model.ndof} DOF')


def check_work(what: str, units: float, detail: str) -> None:
    """
    Refuse a request whose estimated work ``units`` (DOF x solves) exceeds WORK_LIMIT.

    ``what`` names the request ('campbell'), ``detail`` how the estimate
    was made ('100000 speeds x 16 modes x 240 DOF'). Raises
    :class:`WorkLimitError` with the estimate, before any solve.
    """
    if units > WORK_LIMIT:
        raise WorkLimitError(f'{what}: about {units:.3g} work units ({detail}) is above the '
                             f'limit of {WORK_LIMIT:.3g} (about 30 s on a desktop); ask for '
                             'fewer points or modes')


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


def print_json(document: Any) -> None:
    """Print one JSON document on stdout (non-finite numbers become null)."""
    json.dump(_clean(document), sys.stdout, indent=1)
    sys.stdout.write('\n')


def mode_record(mode: Mode) -> dict[str, Any]:
    """JSON record of a Mode (CLI contract)."""
    return {'index': mode.index, 'frequency_hz': mode.frequency_hz,
            'damping_ratio': mode.damping_ratio, 'log_dec': mode.log_dec,
            'whirl': mode.whirl, 'family': mode.family}


def format_table(headers: Sequence[object], rows: Iterable[Sequence[object]]) -> str:
    """Plain-text table with right-aligned columns."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ['  '.join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def fmt_af(value: float) -> str:
    """Amplification factor for people: 'inf' when undamped."""
    return 'undamped' if not math.isfinite(value) else f'{value:.1f}'
