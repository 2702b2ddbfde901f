"""
One pairing of measured resonances with predicted modes, used everywhere.

Hammer-test correlation and calibration (``rotor-model correlate`` /
``calibrate``), the post-test replay's critical speeds
(``rotor_monitor.analysis.resonance``), its ``--calibrate-out`` document and the live
``model_drift`` alarm all pair through :func:`pair`:

* one measured peak pairs with at most one prediction and one prediction
  with at most one peak (Hungarian assignment, scipy's
  ``linear_sum_assignment``);
* a pair needs the same group (engine order, mode family) where both sides
  know it (an empty group matches any);
* the prediction must lie inside the analysis band, where one is given;
* the frequencies must agree within the tolerance, on a log scale (the
  same for a model too high and too low): max(f_p / f_m, f_m / f_p) <=
  1 + ``tolerance_pct`` / 100 (scalar, or one value per prediction, e.g.
  each critical speed's API 684 separation margin);
* where mode shapes exist (a MAC matrix), a pair needs MAC >= ``min_mac``
  and the cost rewards shape agreement.

The cost of a pair is |ln(f_p / f_m)| / ln(1 + tolerance) + (1 - MAC): a
pair at the edge of its tolerance costs as much as a pair of orthogonal
shapes. Everything else is reported unmatched with its nearest prediction
and the reason; unmatched peaks are never fitted.
"""
from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.errors import RotorModelError
from scipy.optimize import linear_sum_assignment

DEFAULT_TOLERANCE_PCT = 10.0
DEFAULT_MIN_MAC = 0.0
_FORBIDDEN = 1e6


@dataclass(frozen=True)
class Pair:
    """
    One measured peak and its prediction (indices into the input lists).

    ``error_pct`` = 100 (f_predicted - f_measured) / f_measured; ``mac`` the
    shape correlation of the pair (NaN without shapes).
    """

    measured: int
    predicted: int
    error_pct: float
    mac: float = math.nan


@dataclass(frozen=True)
class Unmatched:
    """
    A measured peak no prediction explains.

    ``nearest`` the index of the nearest prediction in frequency (None when
    there is none), ``error_pct`` its error as in :class:`Pair`, ``reason``
    why it is not paired, for people.
    """

    measured: int
    nearest: object
    error_pct: float
    reason: str


@dataclass(frozen=True)
class Pairing:
    """
    Result of :func:`pair`.

    ``pairs`` Pair tuple sorted by measured index, ``unmatched`` Unmatched
    tuple of the other measured peaks, ``unpaired_predictions`` indices of
    the predictions no peak took.
    """

    pairs: tuple
    unmatched: tuple
    unpaired_predictions: tuple

    def predicted_for(self) -> dict:
        """Return {measured index: predicted index} of the pairs."""
        return {p.measured: p.predicted for p in self.pairs}


def _groups(values, n, name):
    """Return a tuple of ``n`` group labels ('' = unknown) or raise naming ``name``."""
    if values is None:
        return ('',) * n
    labels = tuple('' if v is None else v for v in values)
    if len(labels) != n:
        raise RotorModelError(f'pairing: {len(labels)} {name} for {n} frequencies')
    return labels


def _same_group(a, b):
    """Return True when two group labels agree or either is unknown ('')."""
    if a == '' or b == '':
        return True
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(float(a), float(b), rel_tol=1e-9)
    return a == b


def pair(measured_hz: ArrayLike, predicted_hz: ArrayLike,
         tolerance_pct: ArrayLike = DEFAULT_TOLERANCE_PCT, *,
         measured_group: Sequence | None = None, predicted_group: Sequence | None = None,
         band_hz: tuple | None = None, mac: ArrayLike | None = None,
         min_mac: float = DEFAULT_MIN_MAC) -> Pairing:
    """
    Pair measured peaks with predictions one-to-one; return a :class:`Pairing`.

    ``measured_hz`` (m,) and ``predicted_hz`` (n,) frequencies in Hz (or any
    one positive unit, e.g. critical speeds in rpm); ``tolerance_pct`` the
    largest ratio of a pair, max(f_p / f_m, f_m / f_p) - 1 in % (scalar or
    (n,) per prediction);
    ``measured_group`` / ``predicted_group`` optional (m,) / (n,) labels
    (order as a float, family as a string; '' or None unknown) that must
    agree; ``band_hz`` optional (low, high) analysis band: predictions
    outside it are not candidates; ``mac`` optional (m, n) shape
    correlation in [0, 1] (NaN where unknown) and ``min_mac`` the least a
    pair needs.
    """
    fm = np.asarray(measured_hz, dtype=float).reshape(-1)
    fp = np.asarray(predicted_hz, dtype=float).reshape(-1)
    if np.any(~(fm > 0)) or np.any(~(fp > 0)):
        raise RotorModelError('pairing: frequencies must be positive and finite')
    tolerance = np.broadcast_to(np.asarray(tolerance_pct, dtype=float), fp.shape)
    if np.any(~(tolerance > 0)):
        raise RotorModelError(f'pairing: tolerance_pct {tolerance_pct!r} must be > 0 %')
    gm = _groups(measured_group, fm.size, 'measured groups')
    gp = _groups(predicted_group, fp.size, 'predicted groups')
    shape = np.full((fm.size, fp.size), np.nan) if mac is None else np.asarray(mac, float)
    if shape.shape != (fm.size, fp.size):
        raise RotorModelError(f'pairing: MAC matrix {shape.shape} for {fm.size} measured and '
                              f'{fp.size} predicted')
    log_ratio = np.log(fp[None, :] / fm[:, None]) if fm.size and fp.size else \
        np.zeros((fm.size, fp.size))
    error = 100.0 * np.expm1(log_ratio)
    limit = np.log1p(tolerance / 100.0)
    in_band = np.ones(fp.size, dtype=bool) if band_hz is None else \
        (fp >= band_hz[0]) & (fp <= band_hz[1])
    group_ok = np.ones((fm.size, fp.size), dtype=bool)
    if measured_group is not None and predicted_group is not None:
        group_ok = np.array([[_same_group(a, b) for b in gp] for a in gm], dtype=bool).reshape(
            fm.size, fp.size)
    close = np.abs(log_ratio) <= limit[None, :]
    shape_ok = ~(shape < min_mac)
    allowed = close & group_ok & in_band[None, :] & shape_ok
    cost = np.abs(log_ratio) / limit[None, :] + np.where(np.isfinite(shape), 1.0 - shape, 0.0)
    pairs = []
    if allowed.any():
        rows, cols = linear_sum_assignment(np.where(allowed, cost, _FORBIDDEN))
        pairs = [Pair(int(i), int(j), float(error[i, j]), float(shape[i, j]))
                 for i, j in zip(rows, cols) if allowed[i, j]]
    paired = {p.measured for p in pairs}
    taken = {p.predicted for p in pairs}
    unmatched = []
    for i in range(fm.size):
        if i in paired:
            continue
        candidates = np.flatnonzero(group_ok[i]) if group_ok[i].any() else np.arange(fp.size)
        if not candidates.size:
            unmatched.append(Unmatched(i, None, math.nan, 'no prediction'))
            continue
        j = int(candidates[np.argmin(np.abs(log_ratio[i, candidates]))])
        if not group_ok[i, j]:
            reason = 'no prediction of the same order/family'
        elif not in_band[j]:
            reason = 'nearest prediction outside the band'
        elif not close[i, j]:
            reason = f'outside the {tolerance[j]:.3g} % tolerance'
        elif not shape_ok[i, j]:
            reason = f'shape MAC {shape[i, j]:.2f} < {min_mac:g}'
        else:
            reason = 'its prediction pairs better with another peak'
        unmatched.append(Unmatched(i, j, float(error[i, j]), reason))
    return Pairing(tuple(sorted(pairs, key=lambda p: p.measured)), tuple(unmatched),
                   tuple(j for j in range(fp.size) if j not in taken))


def follow_shapes(measured_hz: ArrayLike, reference: Sequence, predicted: Sequence,
                  tolerance_pct: float = 100.0) -> list:
    """
    Return the mode of a changed model that continues each peak's mode.

    The result holds, per measured peak, the index in ``predicted`` of the
    mode continuing its ``reference`` mode (list of m ints).

    ``measured_hz`` (m,) Hz; ``reference`` the m modes (rotor_model.modal.Mode)
    the peaks were paired with on one model; ``predicted`` the modes of a
    changed model (same DOF). Pairs by :func:`pair` on frequency with the
    MAC between the reference and predicted shapes (a changed model's modes
    may swap order: the shape says which is which). Raises RotorModelError
    when a peak finds no mode within ``tolerance_pct``.
    """
    from rotor_model.modal import mac
    a = np.column_stack([m.shape for m in reference])
    b = np.column_stack([p.shape for p in predicted])
    if a.shape[0] != b.shape[0]:
        raise RotorModelError(f'pairing: reference shapes have {a.shape[0]} DOF, the changed '
                              f'model {b.shape[0]}; shapes cannot be compared')
    result = pair(measured_hz, [p.frequency_hz for p in predicted], tolerance_pct,
                  mac=mac(a, b))
    if result.unmatched:
        lost = ', '.join(f'{np.asarray(measured_hz)[u.measured]:.2f} Hz' for u in result.unmatched)
        raise RotorModelError(f'pairing: no mode of the changed model continues the peak(s) '
                              f'{lost} within {tolerance_pct:g} %')
    return [p.predicted for p in result.pairs]


def separation_tolerance_pct(predicted_hz: ArrayLike, limit_pct: float = DEFAULT_TOLERANCE_PCT,
                             cluster_pct: float = 2.0) -> np.ndarray:
    """
    Return each prediction's own tolerance (%), (n,): half its separation.

    Half the relative gap (on a log scale) to the nearest other prediction,
    at most ``limit_pct``: a peak halfway between two predictions belongs
    to neither with any confidence. Predictions closer than ``cluster_pct``
    (a y/z or forward/backward pair at low speed) are one cluster, and the
    gap is measured to the nearest prediction outside it.
    """
    f = np.asarray(predicted_hz, dtype=float).reshape(-1)
    with np.errstate(divide='ignore', invalid='ignore'):
        gap = np.abs(np.log(f[None, :] / f[:, None]))
    gap[~(gap > math.log1p(cluster_pct / 100.0))] = np.inf
    half = 100.0 * np.expm1(0.5 * gap.min(axis=1, initial=np.inf))
    return np.minimum(half, limit_pct)
