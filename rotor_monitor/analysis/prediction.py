"""
Predictions the monitor compares against, computed with rotor_model (no ROS).

:func:`compute_prediction` builds the FE model of a rig config and solves its
Campbell diagram and critical speeds; :func:`modes_at` interpolates the
natural frequencies of the tracked modes at a running speed from the
Campbell data (no eigen-solution at run time).
"""
from collections.abc import Sequence
import math
from typing import Optional

import numpy as np
from rotor_model.assembly import build_model
from rotor_model.campbell import campbell, default_speeds
from rotor_model.config import ConfigSource, load_config, RigConfig
from rotor_model.errors import RotorModelError
from rotor_model.units import RPM_PER_RAD_S
from rotor_monitor.records import ModesAtSpeed, Prediction


def compute_prediction(config: RigConfig | ConfigSource,
                       speed_range_rpm: Optional[tuple[float, float]] = None,
                       orders: Optional[Sequence[float]] = None, n_modes: int = 8,
                       n_speeds: int = 41) -> Prediction:
    """
    Return the Prediction of a rig config.

    ``config`` a YAML path, YAML text, dict or RigConfig; ``speed_range_rpm``
    (low, high) reference-shaft rpm of the Campbell grid (default: the
    rotor_model default grid, 0 to 1.30 x the operating maximum);
    ``orders`` order lines (default: the config's analysis orders);
    ``n_modes`` tracked modes; ``n_speeds`` grid points. Raises
    RotorModelError naming the bad field.
    """
    cfg = config if isinstance(config, RigConfig) else load_config(config)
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


class ModeTable:
    """
    The tracked modes of a Prediction laid out for interpolation at a running speed.

    ``speeds_rpm`` (n_speeds,) the Campbell grid; ``frequency_hz`` and
    ``damping_ratio`` (n_modes, n_speeds). :meth:`at` interpolates every
    mode at once (the comparator asks once per spectrum).
    """

    def __init__(self, prediction: Prediction) -> None:
        """Lay out the Campbell data of ``prediction``."""
        camp = prediction.campbell
        modes = camp.modes
        self.speeds_rpm = np.asarray(camp.speeds_rpm, dtype=np.float64)
        self.frequency_hz = np.array([m.frequency_hz for m in modes], np.float64).reshape(
            len(modes), self.speeds_rpm.size)
        self.damping_ratio = np.array([m.damping_ratio for m in modes], np.float64).reshape(
            len(modes), self.speeds_rpm.size)
        self.mode_index = np.array([m.index for m in modes], int)
        self.family = tuple(m.family for m in modes)
        self.whirl = tuple(m.whirl for m in modes)

    def at(self, rpm: float) -> ModesAtSpeed:
        """
        Return the ModesAtSpeed at ``rpm`` (reference shaft).

        Linear in the Campbell data between grid speeds, held constant
        outside the grid (as np.interp).
        """
        rpm = float(rpm)
        speeds = self.speeds_rpm
        if speeds.size == 0:  # a Campbell table without modes: nothing to interpolate
            freq = zeta = np.zeros(len(self.mode_index))
        elif speeds.size < 2:
            column = (slice(None), 0)
            freq, zeta = self.frequency_hz[column], self.damping_ratio[column]
        else:
            j = min(max(int(np.searchsorted(speeds, rpm, side='right')) - 1, 0), speeds.size - 2)
            s = min(max((rpm - speeds[j]) / (speeds[j + 1] - speeds[j]), 0.0), 1.0) \
                if math.isfinite(rpm) else math.nan
            f, z = self.frequency_hz, self.damping_ratio
            freq = f[:, j] + s * (f[:, j + 1] - f[:, j])
            zeta = z[:, j] + s * (z[:, j + 1] - z[:, j])
        return ModesAtSpeed(speed_rpm=rpm, mode_index=self.mode_index, frequency_hz=freq,
                            damping_ratio=zeta, family=self.family, whirl=self.whirl)


def as_received(prediction: Prediction) -> Prediction:
    """
    Return ``prediction`` as the comparator node receives it (through the model/* codecs).

    The offline replay uses this so it alarms on exactly what the live node would.
    The legacy model/* tables carry no instability onsets (the typed CampbellDiagram
    does), so the model's onsets are kept.
    """
    from rotor_monitor.ros import messages
    received = messages.decode_prediction(*messages.encode_prediction(prediction))
    received.campbell.instability_onsets = list(prediction.campbell.instability_onsets)
    return received


def modes_at(prediction: Prediction, rpm: float) -> ModesAtSpeed:
    """
    Return the ModesAtSpeed of every tracked mode at ``rpm`` (reference shaft).

    Frequencies and damping ratios are interpolated linearly in the Campbell
    data (held constant outside its speed grid); see :class:`ModeTable`.
    """
    return ModeTable(prediction).at(rpm)
