"""
Parameter studies of a rig config: sweeps, eigenvalue sensitivities, calibration.

Parameters are dotted paths into the raw rig document (the YAML mapping):
list entries are picked by ``name`` (or index), and a path step that is
neither applies the rest of the path to every entry, so
``bodies.engine_block.mounts.stiffness_scale`` sets all four mounts and
``couplings.c3.stiffness_scale``, ``bearings.b9.k.yy`` or
``bodies.engine_block.mass`` one value. Values are SI numbers; a missing
``stiffness_scale`` reads as 1. Several paths move together as one
parameter: a comma list ``bearings.b9.k.yy,bearings.b10.k.yy`` or a pattern
``couplings.{c6,c7}.stiffness_scale`` (see :func:`expand_parameter`).

A sweep may change the mesh (a section length moves a station onto or off an
element edge; ``elements`` changes the node count), so the shapes of two
values need not share DOF. Modes are then tracked by MAC on the shapes
interpolated at common stations: the nodes of the middle value's mesh, at the
same fraction of each shaft's length, all six DOF linearly interpolated, plus
the rigid bodies' DOF (see :func:`station_shapes`).

Sensitivities of λ (eq. 11) use the right/left eigenvectors of the quadratic
problem D(λ) x = 0, D = λ²M + λC + K (C and K at the running speed):
dλ/dp = −yᴴ (λ² M' + λ C' + K') x / yᴴ (2λM + C) x, with the matrix
derivatives M', C', K' from a central difference of the assembled matrices
(exact for the stiffness scales, which enter linearly).
"""
from collections.abc import Callable, Sequence
import copy
from dataclasses import dataclass, field, replace
import math
import pathlib
import re
from typing import Optional, Union

import numpy as np
from rotor_model.assembly import build_model, RotorModel
from rotor_model.campbell import track_modes
from rotor_model.config import ConfigSource, load_config, load_document
from rotor_model.errors import RotorModelError
from rotor_model.modal import mac, modes
from rotor_model.pairing import follow_shapes
from rotor_model.results import Mode
from rotor_model.units import UREG
from scipy.optimize import least_squares, linear_sum_assignment
import scipy.sparse.linalg as sla
import yaml

ENERGY_FAMILIES = ('lateral', 'torsional', 'axial', 'body')
_DEFAULTS = {'stiffness_scale': 1.0}
_RELATIVE_STEP = 1e-4
INSENSITIVE_PCT = 2.0
_PAIRING_ROUNDS = 4
# Cost per mode and unit |ln c| of a common frequency factor in pair_modes.
_SHIFT_PENALTY = 0.2


def _targets(node, steps, path):
    """Yield (container, key) pairs the dotted ``steps`` address under ``node``."""
    if not steps:
        raise RotorModelError(f'parameter {path!r}: empty path')
    head, rest = steps[0], steps[1:]
    if isinstance(node, list):
        named = [item for item in node if isinstance(item, dict) and item.get('name') == head]
        if head.isdigit() and int(head) < len(node):
            named = [node[int(head)]]
        if named:
            if not rest:
                raise RotorModelError(f'parameter {path!r}: ends at the list entry {head!r}; '
                                      f'name a field of it')
            yield from _targets(named[0], rest, path)
            return
        if not any(isinstance(item, dict) and head in item for item in node) and \
                head not in _DEFAULTS:
            names = [item.get('name') for item in node if isinstance(item, dict)]
            raise RotorModelError(f'parameter {path!r}: no entry named {head!r} and no field '
                                  f'{head!r} in the list; entries: {names}')
        for item in node:
            yield from _targets(item, steps, path)
        return
    if not isinstance(node, dict):
        raise RotorModelError(f'parameter {path!r}: cannot descend into {node!r} at {head!r}')
    if not rest:
        if head not in node and head not in _DEFAULTS:
            raise RotorModelError(f'parameter {path!r}: no field {head!r}; fields here: '
                                  f'{sorted(node)}')
        yield node, head
        return
    if head not in node:
        raise RotorModelError(f'parameter {path!r}: no {head!r} here; fields: {sorted(node)}')
    yield from _targets(node[head], rest, path)


def _si(value, path):
    if isinstance(value, bool):
        raise RotorModelError(f'parameter {path!r}: {value!r} is not a number')
    if isinstance(value, (int, float)):
        return float(value)
    try:
        quantity = UREG.Quantity(str(value))
        return float(quantity.to_base_units().magnitude)
    except Exception:   # noqa: B902 -- pint raises many types for bad text
        raise RotorModelError(f'parameter {path!r}: {value!r} is not a quantity') from None


_BRACES = re.compile(r'\{([^{}]*)\}')


def expand_parameter(path: str) -> list[str]:
    """
    Dotted paths that one parameter ``path`` sets together.

    ``path`` is a comma list of paths, each of which may hold ``{a,b}``
    alternatives (expanded like a shell): ``couplings.{c6,c7}.stiffness_scale``
    -> ``['couplings.c6.stiffness_scale', 'couplings.c7.stiffness_scale']``.
    """
    pieces, depth, start = [], 0, 0
    for i, char in enumerate(path):
        depth += {'{': 1, '}': -1}.get(char, 0)
        if depth < 0:
            break
        if char == ',' and depth == 0:
            pieces.append(path[start:i])
            start = i + 1
    if depth != 0:
        raise RotorModelError(f'parameter {path!r}: unbalanced braces; write a pattern like '
                              f'couplings.{{c6,c7}}.stiffness_scale')
    pieces.append(path[start:])
    expanded = []
    for piece in (p.strip() for p in pieces):
        match = _BRACES.search(piece)
        if match is None:
            expanded.append(piece)
            continue
        choices = [c.strip() for c in match.group(1).split(',')]
        if not all(choices):
            raise RotorModelError(f'parameter {path!r}: empty alternative in '
                                  f'{{{match.group(1)}}}')
        expanded += expand_parameter(','.join(
            piece[:match.start()] + c + piece[match.end():] for c in choices))
    if not all(expanded):
        raise RotorModelError(f'parameter {path!r}: empty path in the list')
    return list(dict.fromkeys(expanded))


def _all_targets(document, path):
    for single in expand_parameter(path):
        yield from _targets(document, single.split('.'), single)


def get_parameter(document: dict, path: str) -> float:
    """
    Return the current SI value of parameter ``path`` in ``document``.

    Every entry the path (or the paths of a list/pattern) addresses must hold
    the same value (else name one entry, e.g.
    ``bodies.engine_block.mounts.m1.stiffness_scale``).
    """
    values = [_si(container.get(key, _DEFAULTS.get(key)), path)
              for container, key in _all_targets(document, path)]
    if not np.allclose(values, values[0], rtol=1e-12, atol=0.0):
        raise RotorModelError(f'parameter {path!r} addresses entries with different values '
                              f'{values}; name one entry')
    return values[0]


def set_parameter(document: dict, path: str, value: float) -> dict:
    """Return a copy of ``document`` with parameter ``path`` (every path) set to ``value`` (SI)."""
    updated = copy.deepcopy(document)
    for container, key in _all_targets(updated, path):
        container[key] = float(value)
    return updated


def build(document: dict, stations: Sequence[str] = ()) -> RotorModel:
    """Validate and assemble a raw rig document into a RotorModel (``stations`` extra nodes)."""
    return build_model(load_config(document), stations)


def _elastic(model, speed, count):
    return [m for m in modes(model, speed, count) if not m.is_rigid]


def station_grid(model: RotorModel) -> dict[str, np.ndarray]:
    """
    Return the common stations of a sweep: shaft name -> node fractions (n,) of its length.

    Shafts are matched by name, so the grid of one mesh can be laid on
    another mesh of the same rig with other section lengths or element counts.
    """
    names = np.array(model.node_shaft[:model.n_shaft_nodes])
    grid = {}
    for shaft in model.config.shafts:
        x = model.node_x[:model.n_shaft_nodes][names == shaft.name]
        grid[shaft.name] = (x - x[0]) / shaft.length
    return grid


def station_shapes(model: RotorModel, shapes: np.ndarray,
                   grid: dict[str, np.ndarray]) -> np.ndarray:
    """
    Shapes of ``model`` at the common stations ``grid`` (from :func:`station_grid`).

    ``shapes`` (ndof, p) complex; returns (6 * stations + body DOF, p): each
    shaft's six node DOF interpolated linearly at the grid fractions of its
    own length, then the rigid bodies' DOF unchanged.
    """
    shapes = np.asarray(shapes).reshape(model.ndof, -1)
    names = np.array(model.node_shaft[:model.n_shaft_nodes])
    parts = []
    for shaft in model.config.shafts:
        if shaft.name not in grid:
            raise RotorModelError(f'shaft {shaft.name!r} is not in the common stations '
                                  f'{sorted(grid)}; a sweep may not add or remove shafts')
        nodes = np.flatnonzero(names == shaft.name)
        x = model.node_x[nodes]
        fraction = (x - x[0]) / shaft.length
        for d in range(6):
            values = shapes[6 * nodes + d]
            parts.append(np.column_stack([
                np.interp(grid[shaft.name], fraction, values[:, j].real)
                + 1j * np.interp(grid[shaft.name], fraction, values[:, j].imag)
                for j in range(values.shape[1])]))
    parts.append(shapes[6 * model.n_shaft_nodes:])
    return np.vstack(parts)


@dataclass
class SweepResult:
    """
    Natural frequencies against one parameter (figs. 16-17).

    ``values`` (n,) SI; ``frequency_hz`` (n, n_modes) of MAC-tracked elastic
    modes, tracks ordered by frequency at the first value; ``family``/``whirl``
    of each track at the middle value; ``change_pct`` the frequency range of
    each track over the sweep in percent of its middle frequency;
    ``body_share`` (n, n_modes) engine-block energy fraction. ``models`` (n,)
    the assembled models and ``tracked`` (n lists of n_modes Modes, each with
    its own model's shape) for response and shape overlays; ``common_stations``
    says whether the mesh changed, so tracking compared shapes interpolated
    at common stations (:func:`station_shapes`) rather than the DOF vectors.
    """

    path: str
    values: np.ndarray
    speed: float
    frequency_hz: np.ndarray
    family: list
    whirl: list
    body_share: np.ndarray
    change_pct: np.ndarray
    models: list = field(default_factory=list, repr=False)
    tracked: list = field(default_factory=list, repr=False)
    common_stations: bool = False

    def sensitive(self, threshold_pct: float = INSENSITIVE_PCT) -> np.ndarray:
        """Boolean (n_modes,): the track moves by more than ``threshold_pct`` over the sweep."""
        return self.change_pct > threshold_pct


def sweep(document: dict, path: str, values: Sequence[float] | np.ndarray, speed: float = 0.0,
          count: int = 10, progress: Callable[[int, int], None] | None = None,
          stations: Sequence[str] = ()) -> SweepResult:
    """
    Solve the elastic modes for each value of parameter ``path`` and track them by MAC.

    ``path`` one parameter (a path, list or pattern, :func:`expand_parameter`);
    ``values`` (n,) SI; ``speed`` reference speed (rad/s); ``count`` elastic
    modes tracked (a few more are solved so tracks can swap in); ``progress``
    optional callable(i, n); ``stations`` extra shaft stations made nodes of
    every model (FRF points). A parameter that changes the mesh is tracked on
    shapes at common stations. Returns a :class:`SweepResult`.
    """
    swept = np.asarray(values, dtype=float)
    models, steps = [], []
    for i, value in enumerate(swept):
        model = build(set_parameter(document, path, value), stations)
        models.append(model)
        steps.append(_elastic(model, speed, count + 6))
        if progress:
            progress(i + 1, len(swept))
    if min(len(step) for step in steps) < count:
        raise RotorModelError(f'sweep of {path!r}: only {min(len(s) for s in steps)} elastic '
                              f'modes at some value; ask for --count at most that')
    mid = len(swept) // 2
    common = any(m.dofs.names != models[0].dofs.names for m in models)
    if common:
        grid = station_grid(models[mid])
        proxies = []
        for model, step in zip(models, steps):
            at_stations = station_shapes(model, np.column_stack([m.shape for m in step]), grid)
            proxies.append([replace(m, index=j, shape=at_stations[:, j])
                            for j, m in enumerate(step)])
        tracked = [[step[p.index] for p in row]
                   for step, row in zip(steps, track_modes(proxies, count))]
    else:
        tracked = track_modes(steps, count)
    freq = np.array([[m.frequency_hz for m in step] for step in tracked])
    body = np.array([[m.energy.get('body', 0.0) for m in step] for step in tracked])
    centre = np.maximum(freq[mid], 1e-12)
    return SweepResult(path, swept, speed, freq, [m.family for m in tracked[mid]],
                       [m.whirl for m in tracked[mid]], body,
                       100.0 * (freq.max(axis=0) - freq.min(axis=0)) / centre,
                       models, tracked, common)


def _matrix_derivatives(document, path, speed, model):
    """Central-difference (dM, dC, dK)/dp of the assembled matrices at ``speed``."""
    value = get_parameter(document, path)
    step = _RELATIVE_STEP * abs(value) if value else _RELATIVE_STEP
    plus = build(set_parameter(document, path, value + step))
    minus = build(set_parameter(document, path, value - step))
    if plus.ndof != model.ndof or minus.ndof != model.ndof:
        raise RotorModelError(f'parameter {path!r} changes the mesh; sensitivities need a '
                              f'parameter that keeps the DOF set')
    sp, sm = plus.system(speed), minus.system(speed)
    return [(a - b) / (2.0 * step) for a, b in zip(sp, sm)]


def _left_vector(m, c, k, lam, right):
    """Left eigenvector y of D(λ) = λ²M + λC + K by inverse iteration on D(σ)ᴴ, σ ≈ λ."""
    sigma = lam * (1.0 + 1e-9)
    dyn = (sigma ** 2 * m + sigma * c + k).conj().T.tocsc().astype(complex)
    lu = sla.splu(dyn)
    y = np.conj(right).copy()
    for _ in range(3):
        y = lu.solve(y)
        y /= np.linalg.norm(y)
    return y


@dataclass
class Sensitivity:
    """
    dλ/dp of one mode for one parameter.

    ``eigenvalue_derivative`` in (rad/s)/unit of p; ``frequency_derivative``
    in Hz/unit; ``normalised`` = (p/f) df/dp (dimensionless: % change of f per
    % change of p).
    """

    mode_index: int
    frequency_hz: float
    family: str
    path: str
    value: float
    eigenvalue_derivative: complex
    frequency_derivative: float
    normalised: float


def sensitivities(document: dict, paths: Sequence[str], speed: float = 0.0, count: int = 10,
                  model: Optional[RotorModel] = None, found: Optional[Sequence[Mode]] = None,
                  ) -> tuple[Sequence[Mode], dict[str, list[Sensitivity]]]:
    """
    Analytic eigenvalue sensitivities of the lowest ``count`` elastic modes.

    Returns (modes, {path: [Sensitivity per mode]}); ``model``/``found``
    reuse an assembled model and its modes at ``speed`` (rad/s).
    """
    model = build(document) if model is None else model
    found = _elastic(model, speed, count) if found is None else found
    m, c, k = model.system(speed)
    lefts = [_left_vector(m, c, k, mode.eigenvalue, mode.shape) for mode in found]
    result = {}
    for path in paths:
        value = get_parameter(document, path)
        dm, dc, dk = _matrix_derivatives(document, path, speed, model)
        rows = []
        for mode, y in zip(found, lefts):
            lam, x = mode.eigenvalue, mode.shape
            numerator = np.vdot(y, (lam ** 2) * (dm @ x) + lam * (dc @ x) + dk @ x)
            denominator = np.vdot(y, 2.0 * lam * (m @ x) + c @ x)
            dlam = complex(-numerator / denominator)
            dfreq = dlam.imag / (2.0 * math.pi)
            rows.append(Sensitivity(mode.index, mode.frequency_hz, mode.family, path, value,
                                    dlam, dfreq, value * dfreq / mode.frequency_hz))
        result[path] = rows
    return found, result


@dataclass
class MeasuredMode:
    """
    A measured natural frequency (Hz) with an optional family to pair it by.

    ``model_hz`` > 0 is the predicted frequency a correlation already paired
    it with (``rotor-model correlate --peaks-yaml``); pairing then follows it.
    """

    frequency_hz: float
    family: str = ''
    model_hz: float = 0.0


def load_measured(source: ConfigSource) -> tuple[list[MeasuredMode], float]:
    """
    Read measured natural frequencies.

    YAML/JSON ``{speed_rpm?: float, measured: [{frequency_hz: 50.2, family?: body}]}``
    (the ``rotor-model correlate`` output) or ``frequency: '50 Hz'`` entries.
    Returns (list of MeasuredMode, speed in rad/s).
    """
    from rotor_model.units import parse_quantity
    document = load_document(source)
    entries = document.get('measured', document.get('modes'))
    if not isinstance(entries, list) or not entries:
        raise RotorModelError(f'{source}: needs a non-empty list "measured: [{{frequency_hz: '
                              f'...}}]"')
    found = []
    for i, entry in enumerate(entries):
        where = f'{source}: measured[{i}]'
        if not isinstance(entry, dict):
            entry = {'frequency_hz': entry}
        raw = entry.get('frequency_hz', entry.get('frequency'))
        frequency = parse_quantity(raw, 'Hz', where + '.frequency_hz')
        family = entry.get('family') or ''
        if frequency <= 0:
            raise RotorModelError(f'{where}.frequency_hz: must be > 0, got {raw!r}')
        if family and family not in ENERGY_FAMILIES + ('coupled',):
            raise RotorModelError(f'{where}.family: {family!r} is not one of '
                                  f'{list(ENERGY_FAMILIES) + ["coupled"]}')
        model_hz = parse_quantity(entry.get('model_hz', 0.0), 'Hz', where + '.model_hz')
        found.append(MeasuredMode(frequency, family, max(0.0, model_hz)))
    speed_rpm = parse_quantity(document.get('speed_rpm', 0.0), 'rpm', f'{source}: speed_rpm')
    return found, speed_rpm * 2.0 * math.pi / 60.0


def pair_modes(measured: Sequence[MeasuredMode], predicted: Sequence[Mode],
               reference: Optional[Sequence[Mode]] = None) -> list[Mode]:
    """
    Pair measured to predicted modes one-to-one by frequency and family.

    Cost per pair |ln(c·f_p/f_m)| + (1 − the predicted mode's energy share
    in the measured family, when one is given), Hungarian assignment. The
    common factor c (tried at every measured/predicted ratio, with a penalty
    0.2 |ln c| per mode) lets a model whose frequencies are all off by a similar
    factor, the usual case before calibration, pair mode for mode rather
    than by nearest absolute frequency. Measured modes that carry
    ``model_hz`` pair with the predicted mode nearest to it instead; on
    another model than the one that ``model_hz`` belongs to, whose modes
    paired that way are ``reference``, they pair by shape (MAC against
    ``reference``) and frequency through :func:`rotor_model.pairing.pair`.
    Returns the predicted mode for each measured one (list).
    """
    if len(predicted) < len(measured):
        raise RotorModelError(f'{len(measured)} measured modes but only {len(predicted)} '
                              f'predicted; solve more modes')
    fm = np.array([m.frequency_hz for m in measured])
    fp = np.array([p.frequency_hz for p in predicted])
    family_cost = np.zeros((len(fm), len(fp)))
    for i, m in enumerate(measured):
        if m.family in ENERGY_FAMILIES:
            family_cost[i] = [1.0 - p.energy.get(m.family, 0.0) for p in predicted]
    if reference is not None and all(m.model_hz > 0 for m in measured):
        # model_hz named modes of the reference model, not of this one: follow their shapes.
        return [predicted[j] for j in follow_shapes(fm, reference, predicted)]
    if all(m.model_hz > 0 for m in measured):
        # The correlation already paired each peak with a model mode: follow that pairing.
        target = np.array([m.model_hz for m in measured])
        cost = np.abs(np.log(fp[None, :] / target[:, None]))
        rows, cols = linear_sum_assignment(cost)
        return [predicted[j] for _, j in sorted(zip(rows, cols))]
    log_ratio = np.log(fp[None, :] / fm[:, None])
    best = None
    for shift in np.unique(np.round(-log_ratio, 12)):
        cost = np.abs(log_ratio + shift) + family_cost
        rows, cols = linear_sum_assignment(cost)
        total = cost[rows, cols].sum() + _SHIFT_PENALTY * len(fm) * abs(shift)
        if best is None or total < best[0]:
            best = (total, rows, cols)
    # An empty ``measured`` returned above (all() of nothing), so the loop ran at least once.
    assert best is not None
    _, rows, cols = best
    return [predicted[j] for _, j in sorted(zip(rows, cols))]


def _follow(reference, current):
    """Pick the mode of ``current`` with the best MAC (and nearest frequency) per reference."""
    a = np.column_stack([m.shape for m in reference])
    b = np.column_stack([m.shape for m in current])
    fa = np.array([m.frequency_hz for m in reference])
    fb = np.array([m.frequency_hz for m in current])
    cost = (1.0 - mac(a, b)) + 0.5 * np.abs(fa[:, None] - fb[None, :]) / fa[:, None]
    rows, cols = linear_sum_assignment(cost)
    return [current[j] for _, j in sorted(zip(rows, cols))]


@dataclass
class CalibrationResult:
    """
    Outcome of :func:`calibrate`.

    ``before``/``after`` parameter values (SI) by path; ``rows`` one dict per
    measured mode: measured_hz, family, before_hz, after_hz, before_error_pct,
    after_error_pct; ``document`` the updated raw rig mapping.
    """

    paths: list
    before: dict
    after: dict
    rows: list
    document: dict
    iterations: int
    cost: float


def calibrate(document: dict, measured: Sequence[MeasuredMode], paths: Sequence[str],
              bounds: Sequence[tuple[float, float]], speed: float = 0.0,
              count: Optional[int] = None, max_iterations: int = 40) -> CalibrationResult:
    """
    Fit parameters ``paths`` so the predicted frequencies match ``measured``.

    Least squares on relative frequency errors (scipy trf, ``bounds`` a list
    of (low, high) SI per path) with the analytic sensitivities as Jacobian.
    Measured modes are paired to predicted ones by :func:`pair_modes` and
    followed by MAC while the parameters move; at each fitted point they are
    paired afresh, and the fit repeats (at most 4 rounds) until the pairing
    holds. Returns :class:`CalibrationResult`.
    """
    x0 = np.array([get_parameter(document, p) for p in paths])
    scale = np.where(x0 != 0.0, np.abs(x0), 1.0)
    low = np.array([b[0] for b in bounds]) / scale
    high = np.array([b[1] for b in bounds]) / scale
    for path, x, (lo, hi) in zip(paths, x0, bounds):
        if not lo < hi or not lo <= x <= hi:
            raise RotorModelError(f'parameter {path!r}: start value {x:g} must lie within the '
                                  f'bounds {lo:g}..{hi:g} (low < high)')
    if count is None:
        # Enough modes to hold every peak's mode: the one a correlation named (model_hz) may
        # lie above the lowest 3n + 6 (a 352 Hz flywheel mode is the 15th of SmEARF).
        count = max(12, 3 * len(measured) + 6)
        top_hz = 1.2 * max(max(m.frequency_hz, m.model_hz) for m in measured)
        nominal = build(document)
        while count < nominal.ndof:
            found = _elastic(nominal, speed, count)
            if found and found[-1].frequency_hz >= top_hz:
                break
            count *= 2
        count = min(count, nominal.ndof)
    fm = np.array([m.frequency_hz for m in measured])
    state = {}

    def solve(z):
        key = tuple(np.round(z, 14))
        if key not in state:
            doc = document
            for path, value in zip(paths, z * scale):
                doc = set_parameter(doc, path, value)
            model = build(doc)
            found = _elastic(model, speed, count)
            paired = pair_modes(measured, found) if 'reference' not in state else _follow(
                state['reference'], found)
            state['reference'] = paired
            state[key] = (doc, model, paired)
        return state[key]

    def residual(z):
        _, _, paired = solve(z)
        return (np.array([p.frequency_hz for p in paired]) - fm) / fm

    def jacobian(z):
        doc, model, paired = solve(z)
        _, table = sensitivities(doc, paths, speed, model=model, found=paired)
        return np.column_stack([[s.frequency_derivative * sc for s in table[p]] / fm
                                for p, sc in zip(paths, scale)])

    before_modes = solve(x0 / scale)[2]
    z, evaluations = x0 / scale, 0
    for _ in range(_PAIRING_ROUNDS):
        fit = least_squares(residual, z, jac=jacobian, bounds=(low, high),
                            max_nfev=max_iterations, xtol=1e-10, ftol=1e-12, gtol=1e-12)
        z, evaluations = fit.x, evaluations + fit.nfev
        doc, model, followed = solve(z)
        # Re-pair from scratch at the fitted point: stop once the pairing holds.
        fresh = pair_modes(measured, _elastic(model, speed, count), before_modes)
        if all(abs(a.eigenvalue - b.eigenvalue) <= 1e-9 * abs(a.eigenvalue)
               for a, b in zip(fresh, followed)):
            break
        state.clear()
        state['reference'] = fresh
    doc, _, after_modes = solve(z)
    rows = []
    for m, b, a in zip(measured, before_modes, after_modes):
        rows.append({'measured_hz': m.frequency_hz, 'family': m.family or a.family,
                     'before_hz': b.frequency_hz, 'after_hz': a.frequency_hz,
                     'before_error_pct': 100.0 * (b.frequency_hz / m.frequency_hz - 1.0),
                     'after_error_pct': 100.0 * (a.frequency_hz / m.frequency_hz - 1.0)})
    return CalibrationResult(list(paths), dict(zip(paths, x0)), dict(zip(paths, z * scale)),
                             rows, doc, int(evaluations), float(fit.cost))


def write_document(document: dict, path: Union[str, pathlib.Path], header: str = '') -> None:
    """Write a raw rig mapping as YAML (``header`` lines become comments)."""
    text = ''.join(f'# {line}\n' for line in header.splitlines())
    text += yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=99)
    try:
        pathlib.Path(path).write_text(text)
    except OSError as err:
        raise RotorModelError(f'{path}: cannot write the config ({err.strerror})') from None
