"""
Campbell diagram with MAC mode tracking, critical speeds and instability onsets (eq. 11).

Modes are solved at each speed and matched to the previous speed's modes by
maximum MAC (Hungarian assignment, with frequency proximity as tie-breaker),
so tracks survive crossings of forward/backward and lateral/torsional modes.
Critical speeds are the intersections of each tracked elastic mode with each
order line f = order × N/60, each refined by one extra solve at the crossing;
instability onsets the speeds where a tracked mode's damping ratio crosses zero.
"""
import math
from typing import Callable, Optional, Sequence, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from rotor_model import api684
from rotor_model.errors import RotorModelError
from rotor_model.modal import blas_single_thread, mac, modes, same_physical_mode
from rotor_model.results import (
    CampbellResult,
    CriticalSpeed,
    Family,
    InstabilityOnset,
    Mode,
    TrackedMode,
    Whirl,
)
from scipy.optimize import linear_sum_assignment

if TYPE_CHECKING:
    from rotor_model.assembly import RotorModel
    from rotor_model.config import RigConfig

# solve_at(mode_index, speed index, rpm) -> (Hz, ζ) of the mode continuing that track, or None
SolveAt = Callable[[int, int, float], Optional[tuple[float, float]]]

RPM = 60.0 / (2.0 * math.pi)
_MARGIN_MODES = 4
DEFAULT_MAX_RPM = 6000.0      # assumed maximum operating speed of a config without a range
# Grid top over the operating maximum: the largest API 684 margin above the range, plus
# room for a critical just beyond it to be bracketed by a grid interval.
RANGE_FACTOR = 1.0 + api684.MAX_MARGIN_ABOVE_PCT / 100.0 + 0.04
GRID_STEP = 0.025             # default grid step, fraction of the operating maximum
UNSTABLE_ZETA = -1e-6         # ζ below this is negative damping, not solver noise


def default_speed_range(config: 'RigConfig') -> tuple[float, str]:
    """
    Return (top of the default grid in rad/s, a sentence saying how it was chosen).

    Top = :data:`RANGE_FACTOR` × the maximum operating speed, or × 6000 rpm
    (:data:`DEFAULT_MAX_RPM`) when the config has no ``operating_range``.
    """
    if config.operating_range:
        top = config.operating_range.max
        source = f'the maximum operating speed {top * RPM:.0f} rpm'
    else:
        top = DEFAULT_MAX_RPM / RPM
        source = (f'{DEFAULT_MAX_RPM:.0f} rpm (no operating_range in the config: '
                  'set one for API 684 margins)')
    return RANGE_FACTOR * top, (f'default speed grid 0-{RANGE_FACTOR * top * RPM:.0f} rpm = '
                                f'{RANGE_FACTOR:.2f} x {source}')


def default_speeds(config: 'RigConfig', count: Optional[int] = None) -> np.ndarray:
    """
    Return the default speed grid (rad/s), the one rule the CLI and model_node share.

    0 to :data:`RANGE_FACTOR` × the operating maximum (covering API 684's
    largest required margin, 26 %), in steps of :data:`GRID_STEP` × that
    maximum unless ``count`` points are asked for.
    """
    top, _ = default_speed_range(config)
    if count is None:
        count = int(math.ceil(RANGE_FACTOR / GRID_STEP)) + 1
    return np.linspace(0.0, top, int(count))


def track_modes(steps: Sequence[Sequence[Mode]], count: int) -> list[list[Mode]]:
    """
    Order per-speed mode lists so that column j follows one physical mode.

    ``steps`` is a list (per speed) of Mode lists; returns a list (per speed)
    of ``count`` Modes, matched to the previous speed by MAC.
    """
    tracked = [list(steps[0][:count])]
    for i, current in enumerate(steps[1:], 1):
        previous = tracked[-1]
        if len(current) < len(previous):
            raise RotorModelError(f'track_modes: speed {i} has {len(current)} modes, fewer than '
                                  f'the {len(previous)} tracked; solve as many at every speed')
        a = np.column_stack([m.shape for m in previous])
        b = np.column_stack([m.shape for m in current])
        fa = np.array([m.frequency_hz for m in previous])
        fb = np.array([m.frequency_hz for m in current])
        scale = np.maximum(fa[:, None], 1.0)
        cost = (1.0 - mac(a, b)) + 0.5 * np.abs(fa[:, None] - fb[None, :]) / scale
        # Rows <= columns: every previous mode is assigned, rows in order (0, 1, ...).
        _, cols = linear_sum_assignment(cost)
        tracked.append([current[c] for c in cols])
    return tracked


def _keep_pairs(model, step, count):
    """
    Raise ``count`` until every tracked mode's lateral pair partner in ``step`` is tracked.

    The partner of a planar mode on anisotropic supports (its other plane)
    need not be its neighbour in frequency, so the whole solved list is searched.
    """
    while True:
        partners = [j for i in range(count) for j in range(count, len(step))
                    if same_physical_mode(model, step[i], step[j])]
        if not partners:
            return count
        count = max(partners) + 1


def campbell(model: 'RotorModel', speeds: Optional[ArrayLike] = None, count: int = 12,
             orders: Optional[Sequence[float]] = None,
             progress: Optional[Callable[[int, int], object]] = None) -> CampbellResult:
    """
    Campbell diagram of ``model`` over reference ``speeds`` (rad/s).

    ``speeds`` default to :func:`default_speeds` (and the result's
    ``speed_range_note`` says so); ``count`` elastic + rigid modes are
    tracked, one more when the last one's lateral pair partner would be
    cut off (a few extra are solved so tracks can swap in); ``orders``
    default to the config's analysis orders. ``progress`` is an optional
    callable(i, n). Returns CampbellResult with frequencies (Hz) and damping
    per tracked mode, the critical speeds (each refined by one solve at the
    crossing) and the instability onsets.
    """
    with blas_single_thread():   # tracking's many small MAC products too, not only the solves
        return _campbell(model, speeds, count, orders, progress)


def _campbell(model: 'RotorModel', speeds: Optional[ArrayLike], count: int,
              orders: Optional[Sequence[float]],
              progress: Optional[Callable[[int, int], object]]) -> CampbellResult:
    """Campbell diagram of :func:`campbell` (its arguments), BLAS already single-threaded."""
    cfg = model.config
    note = ''
    if speeds is None:
        speeds = default_speeds(cfg)
        note = default_speed_range(cfg)[1]
    grid = np.asarray(speeds, dtype=float)
    analysis_orders = list(orders) if orders else cfg.analysis_orders
    steps = []
    for i, speed in enumerate(grid):
        steps.append(modes(model, float(speed), count + _MARGIN_MODES))
        if progress:
            progress(i + 1, len(grid))
    # Overdamped roots can leave a speed with fewer oscillating modes than asked for.
    available = min(len(step) for step in steps)
    tracked = track_modes(steps, min(available,
                                     _keep_pairs(model, steps[0], min(count, available))))
    mid = len(grid) // 2
    result_modes = []
    for j in range(len(tracked[0])):
        column = [step[j] for step in tracked]
        family: Family
        whirl: Whirl
        if column[0].is_rigid:
            family, whirl = 'rigid', 'none'
        else:
            family, whirl = column[mid].family, column[mid].whirl
        result_modes.append(TrackedMode(
            j, family, whirl, np.array([m.frequency_hz for m in column]),
            np.array([m.damping_ratio for m in column])))
    # Sorted by damped natural frequency at the first speed; ``column`` keeps the shapes.
    order = sorted(range(len(result_modes)), key=lambda j: result_modes[j].frequency_hz[0])
    result_modes = [result_modes[j] for j in order]
    shapes = [[step[j] for step in tracked] for j in order]
    for j, t in enumerate(result_modes):
        t.index = j
    op = cfg.operating_range
    op_rpm = (op.min * RPM, op.max * RPM) if op else (0.0, grid[-1] * RPM)
    rpm = grid * RPM
    result = CampbellResult(rpm, result_modes, analysis_orders, [], op_rpm,
                            speed_range_note=note)

    def solve_at(mode_index: int, i: int, n_rpm: float) -> Optional[tuple[float, float]]:
        """Frequency (Hz) and ζ at ``n_rpm`` of the mode that continues track ``mode_index``."""
        found = [m for m in modes(model, n_rpm / RPM, count + _MARGIN_MODES) if not m.is_rigid]
        if not found:
            return None
        near = shapes[mode_index][i]
        score = mac(near.shape[:, None], np.column_stack([m.shape for m in found]))[0]
        best = found[int(np.argmax(score))]
        return best.frequency_hz, best.damping_ratio

    result.critical_speeds = critical_speeds(result, solve_at)
    result.instability_onsets = instability_onsets(model, result)
    return result


def critical_speeds(result: CampbellResult,
                    solve_at: Optional[SolveAt] = None) -> list[CriticalSpeed]:
    """
    Intersections of every tracked elastic mode with every order line.

    Each crossing is bracketed by a grid interval and interpolated; when
    ``solve_at(mode_index, i, rpm) -> (Hz, ζ) | None`` is given, the mode is
    solved at that first estimate and the crossing re-interpolated in the
    half-interval that still brackets it. Returns CriticalSpeed records
    sorted by rpm, each with damping ratio, AF and API 684 required/actual
    separation margin against the operating range.
    """
    rpm = result.speeds_rpm
    op_min, op_max = result.operating_range_rpm
    found = []
    for mode in result.modes:
        if mode.family == 'rigid':
            continue
        for order in result.orders:
            gap = mode.frequency_hz - order * rpm / 60.0
            for i in np.flatnonzero(np.sign(gap[:-1]) * np.sign(gap[1:]) <= 0):
                if gap[i] == gap[i + 1]:
                    continue
                t = gap[i] / (gap[i] - gap[i + 1])
                if i > 0 and t == 0.0:
                    continue   # a grid point on the line was counted by the previous interval
                lo = (rpm[i], mode.frequency_hz[i], mode.damping_ratio[i])
                hi = (rpm[i + 1], mode.frequency_hz[i + 1], mode.damping_ratio[i + 1])
                n_c, freq, zeta = _cross(lo, hi, order)
                if solve_at is not None and 0.0 < t < 1.0:
                    at = solve_at(mode.index, int(i) if t < 0.5 else int(i) + 1, n_c)
                    if at is not None:
                        mid = (n_c, at[0], at[1])
                        inner = lo if (lo[1] - order * lo[0] / 60) * (at[0] - order * n_c / 60) \
                            <= 0 else hi
                        n_c, freq, zeta = _cross(inner, mid, order)
                if n_c <= 0:
                    continue
                af = api684.amplification_factor(zeta)
                found.append(CriticalSpeed(
                    float(n_c), float(order), mode.index, float(freq), mode.family, mode.whirl,
                    float(zeta), float(af),
                    float(api684.required_margin_pct(af, n_c, op_min, op_max)),
                    float(api684.actual_margin_pct(n_c, op_min, op_max))))
    found.sort(key=lambda c: c.rpm)
    return found


def _cross(a, b, order):
    """Linear crossing of (rpm, Hz, ζ) points ``a``, ``b`` with the order line: (rpm, Hz, ζ)."""
    ga, gb = a[1] - order * a[0] / 60.0, b[1] - order * b[0] / 60.0
    t = ga / (ga - gb) if ga != gb else 0.0
    return tuple(x + t * (y - x) for x, y in zip(a, b))


def mechanisms(model: 'RotorModel') -> str:
    """
    Name what makes ``model`` non-conservative, so a mode can lose its damping.

    'rotating damping (shafts ...)' when shafts have internal damping (the
    circulatory Ω K_rd term), 'cross-coupled bearings (...)' when a bearing's
    k_yz ≠ k_zy; 'no destabilising term found' otherwise.
    """
    cfg = model.config
    found = []
    if model.Krd.nnz and abs(model.Krd).max() > 0:
        names = [s.name for s in cfg.shafts if s.material
                 and cfg.materials[s.material].internal_damping > 0]
        found.append('rotating damping' + (f' (shafts {", ".join(names)})' if names else ''))
    skew = [b.name for b in cfg.bearings if b.k is not None and b.k.yz != b.k.zy]
    if skew:
        found.append(f'cross-coupled bearings ({", ".join(skew)})')
    return ' + '.join(found) or 'no destabilising term found'


def instability_onsets(model: 'RotorModel', result: CampbellResult) -> list[InstabilityOnset]:
    """
    Onset speeds of every tracked mode of ``result`` whose damping ratio crosses zero.

    ``model`` names the mechanism (:func:`mechanisms`). A mode is unstable
    where ζ < :data:`UNSTABLE_ZETA`; the onset is interpolated where ζ = 0
    (or is the first speed, ``from_start``, when it is unstable there).
    One record per mode and onset, sorted by rpm.
    """
    rpm = np.asarray(result.speeds_rpm, dtype=float)
    mechanism = None
    found = []
    for mode in result.modes:
        if mode.family == 'rigid':
            continue
        zeta = np.asarray(mode.damping_ratio, dtype=float)
        unstable = zeta < UNSTABLE_ZETA
        starts = np.flatnonzero(unstable & ~np.r_[False, unstable[:-1]])
        for i in starts:
            if i == 0:
                onset, freq = rpm[0], mode.frequency_hz[0]
            else:
                t = zeta[i - 1] / (zeta[i - 1] - zeta[i]) if zeta[i - 1] > 0 else 1.0
                onset = rpm[i - 1] + t * (rpm[i] - rpm[i - 1])
                freq = mode.frequency_hz[i - 1] + t * (mode.frequency_hz[i]
                                                       - mode.frequency_hz[i - 1])
            end = i + int(np.argmax(~unstable[i:])) if not unstable[i:].all() else len(zeta)
            worst = i + int(np.argmin(zeta[i:end]))
            if mechanism is None:
                mechanism = mechanisms(model)
            found.append(InstabilityOnset(float(onset), mode.index, mode.family, mode.whirl,
                                          float(freq), float(zeta[worst]), float(rpm[worst]),
                                          mechanism, bool(i == 0)))
    found.sort(key=lambda o: o.rpm)
    return found
