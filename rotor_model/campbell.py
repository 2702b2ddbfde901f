"""
Campbell diagram with MAC mode tracking, and critical speeds (eq. 11).

Modes are solved at each speed and matched to the previous speed's modes by
maximum MAC (Hungarian assignment, with frequency proximity as tie-breaker),
so tracks survive crossings of forward/backward and lateral/torsional modes.
Critical speeds are the intersections of each tracked elastic mode with each
order line f = order × N/60.
"""
import math

import numpy as np
from rotor_model import api684
from rotor_model.modal import mac, modes
from rotor_model.results import CampbellResult, CriticalSpeed, TrackedMode
from scipy.optimize import linear_sum_assignment

RPM = 60.0 / (2.0 * math.pi)
_MARGIN_MODES = 4


def default_speeds(config, count=41):
    """Speed grid (rad/s): 0 to 1.25 × the operating maximum (or 6000 rpm if none)."""
    top = config.operating_range.max if config.operating_range else 6000.0 / RPM
    return np.linspace(0.0, 1.25 * top, count)


def track_modes(steps, count):
    """
    Order per-speed mode lists so that column j follows one physical mode.

    ``steps`` is a list (per speed) of Mode lists; returns a list (per speed)
    of ``count`` Modes, matched to the previous speed by MAC.
    """
    tracked = [steps[0][:count]]
    for current in steps[1:]:
        previous = tracked[-1]
        a = np.column_stack([m.shape for m in previous])
        b = np.column_stack([m.shape for m in current])
        fa = np.array([m.frequency_hz for m in previous])
        fb = np.array([m.frequency_hz for m in current])
        scale = np.maximum(fa[:, None], 1.0)
        cost = (1.0 - mac(a, b)) + 0.5 * np.abs(fa[:, None] - fb[None, :]) / scale
        rows, cols = linear_sum_assignment(cost)
        nxt = [None] * len(previous)
        for r, c in zip(rows, cols):
            nxt[r] = current[c]
        tracked.append(nxt)
    return tracked


def campbell(model, speeds=None, count=12, orders=None, progress=None):
    """
    Campbell diagram of ``model`` over reference ``speeds`` (rad/s).

    ``count`` elastic + rigid modes are tracked (a few extra are solved so
    tracks can swap in); ``orders`` default to the config's analysis orders.
    ``progress`` is an optional callable(i, n). Returns CampbellResult with
    frequencies (Hz) and damping per tracked mode, and the critical speeds.
    """
    cfg = model.config
    speeds = default_speeds(cfg) if speeds is None else np.asarray(speeds, dtype=float)
    orders = list(orders) if orders else cfg.analysis_orders
    steps = []
    for i, speed in enumerate(speeds):
        steps.append(modes(model, float(speed), count + _MARGIN_MODES))
        if progress:
            progress(i + 1, len(speeds))
    # Overdamped roots can leave a speed with fewer oscillating modes than asked for.
    tracked = track_modes(steps, min(count, min(len(step) for step in steps)))
    mid = len(speeds) // 2
    result_modes = []
    for j in range(len(tracked[0])):
        column = [step[j] for step in tracked]
        if column[0].is_rigid:
            family, whirl = 'rigid', 'none'
        else:
            family, whirl = column[mid].family, column[mid].whirl
        result_modes.append(TrackedMode(
            j, family, whirl, np.array([m.frequency_hz for m in column]),
            np.array([m.damping_ratio for m in column])))
    result_modes.sort(key=lambda t: t.frequency_hz[0])
    for j, t in enumerate(result_modes):
        t.index = j
    op = cfg.operating_range
    op_rpm = (op.min * RPM, op.max * RPM) if op else (0.0, speeds[-1] * RPM)
    rpm = speeds * RPM
    result = CampbellResult(rpm, result_modes, orders, [], op_rpm)
    result.critical_speeds = critical_speeds(result)
    return result


def critical_speeds(result):
    """
    Intersections of every tracked elastic mode with every order line.

    Returns CriticalSpeed records sorted by rpm, each with damping ratio, AF
    and API 684 required/actual separation margin against the operating range.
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
                n_c = rpm[i] + t * (rpm[i + 1] - rpm[i])
                if n_c <= 0:
                    continue
                freq = mode.frequency_hz[i] + t * (mode.frequency_hz[i + 1] - mode.frequency_hz[i])
                zeta = mode.damping_ratio[i] + t * (mode.damping_ratio[i + 1]
                                                    - mode.damping_ratio[i])
                af = api684.amplification_factor(zeta)
                found.append(CriticalSpeed(
                    float(n_c), float(order), mode.index, float(freq), mode.family, mode.whirl,
                    float(zeta), float(af),
                    float(api684.required_margin_pct(af, n_c, op_min, op_max)),
                    float(api684.actual_margin_pct(n_c, op_min, op_max))))
    found.sort(key=lambda c: c.rpm)
    return found
