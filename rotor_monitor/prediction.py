"""
Predictions the monitor compares against, computed with rotor_model (no ROS).

:func:`compute_prediction` builds the FE model of a rig config and solves its
Campbell diagram and critical speeds; :func:`modes_at` interpolates the
natural frequencies of the tracked modes at a running speed from the
Campbell data (no eigen-solution at run time).
"""
import math

import numpy as np
from rotor_model.assembly import build_model
from rotor_model.campbell import campbell, default_speeds
from rotor_model.config import load_config
from rotor_model.errors import RotorModelError
from rotor_monitor.records import ModesAtSpeed, Prediction

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def compute_prediction(config, speed_range_rpm=None, orders=None, n_modes=8, n_speeds=41):
    """
    Return the Prediction of a rig config.

    ``config`` a YAML path, YAML text, dict or RigConfig; ``speed_range_rpm``
    (low, high) reference-shaft rpm of the Campbell grid (default: the
    rotor_model default grid, 0 to 1.25 x the operating maximum);
    ``orders`` order lines (default: the config's analysis orders);
    ``n_modes`` tracked modes; ``n_speeds`` grid points. Raises
    RotorModelError naming the bad field.
    """
    cfg = config if hasattr(config, 'analysis_orders') else load_config(config)
    if n_modes < 1:
        raise RotorModelError(f'n_modes={n_modes}, must be >= 1')
    if n_speeds < 2:
        raise RotorModelError(f'n_speeds={n_speeds}, must be >= 2')
    speeds = default_speeds(cfg, int(n_speeds))
    if speed_range_rpm is not None:
        lo, hi = (float(v) for v in speed_range_rpm)
        if not 0.0 <= lo < hi:
            raise RotorModelError(
                f'speed_range_rpm=({lo:g}, {hi:g}), must be 0 <= low < high (rpm)')
        speeds = np.linspace(lo, hi, int(n_speeds)) / RPM_PER_RAD_S
    if orders is not None and any(not o > 0 for o in orders):
        raise RotorModelError(f'orders={list(orders)}, every order must be > 0')
    result = campbell(build_model(cfg), speeds, count=int(n_modes),
                      orders=list(orders) if orders else None)
    return Prediction(critical_speeds=list(result.critical_speeds), campbell=result, rig=cfg.rig)


def modes_at(prediction, rpm):
    """
    Return the ModesAtSpeed of every tracked mode at ``rpm`` (reference shaft).

    Frequencies and damping ratios are interpolated linearly in the Campbell
    data (held constant outside its speed grid).
    """
    camp = prediction.campbell
    speeds = np.asarray(camp.speeds_rpm, dtype=np.float64)
    modes = camp.modes
    if not modes:
        return ModesAtSpeed(float(rpm), np.zeros(0, int), np.zeros(0), np.zeros(0), (), ())
    freq = camp.frequencies_at(rpm)
    zeta = np.array([np.interp(rpm, speeds, m.damping_ratio) for m in modes])
    return ModesAtSpeed(
        speed_rpm=float(rpm), mode_index=np.array([m.index for m in modes]), frequency_hz=freq,
        damping_ratio=zeta, family=tuple(m.family for m in modes),
        whirl=tuple(m.whirl for m in modes))
