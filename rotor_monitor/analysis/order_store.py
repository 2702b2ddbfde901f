"""
Bounded stores of order-tracking results against speed (no ROS).

A whole bag's order points and order spectra are accumulated in log-spaced
speed bins (:class:`SpeedBins`), so memory does not grow with the recording:
:class:`OrderTrackStore` keeps the mean order tracks per pass direction,
:class:`OrderSpectrumStore` the mean order spectra (the order map).
:func:`displacement_amplitude` turns a track's acceleration into displacement.
"""
from collections.abc import Iterable, Sequence
import math

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.errors import ConfigError
from rotor_model.units import RPM_PER_RAD_S
from rotor_monitor.analysis.order_tracking import DIRECTIONS, OrderPoint, OrderSpectrum


class SpeedBins:
    """
    Log-spaced speed bins (rpm) shared by the bounded accumulators.

    ``low_rpm`` .. ``high_rpm`` split into bins ``width_pct`` percent wide;
    :meth:`index` maps speeds to bin numbers (-1 outside).
    """

    def __init__(self, low_rpm: float, high_rpm: float, width_pct: float) -> None:
        """Cover [low_rpm, high_rpm] with bins of ``width_pct`` % of their speed."""
        if not 0 < low_rpm < high_rpm or not width_pct > 0:
            raise ConfigError(f'speed bins {low_rpm:g}..{high_rpm:g} rpm, {width_pct:g} %: '
                              'need 0 < low < high and width > 0')
        self.step = math.log1p(width_pct / 100.0)
        self.low = float(low_rpm)
        self.count = int(math.ceil(math.log(high_rpm / low_rpm) / self.step))
        self.centres_rpm = self.low * np.exp((np.arange(self.count) + 0.5) * self.step)

    def index(self, rpm: float | ArrayLike) -> int | np.ndarray:
        """Return the bin index of each speed in ``rpm`` (array or float), -1 outside the bins."""
        if isinstance(rpm, float):
            if not rpm > self.low or not math.isfinite(rpm):
                return -1
            k = int(math.log(rpm / self.low) / self.step)
            return k if k < self.count else -1
        with np.errstate(divide='ignore', invalid='ignore'):
            i = np.floor(np.log(np.asarray(rpm, dtype=np.float64) / self.low) / self.step)
        i = np.where(np.isfinite(i), i, -1).astype(np.int64)
        return np.where((i >= 0) & (i < self.count), i, -1)


class OrderTrackStore:
    """
    Order tracks against speed, binned so memory does not grow with bag length.

    Per direction (DIRECTIONS), speed bin, order and channel it keeps the
    point count, the sum of speeds, of the complex amplitudes and of their
    moduli. :meth:`track` returns the mean track of one order and channel.
    """

    def __init__(self, orders: ArrayLike, channels: Iterable[str], bins: SpeedBins) -> None:
        """Accumulate ``orders`` (n_orders,) of ``channels`` in SpeedBins ``bins``."""
        self.orders = np.asarray(orders, dtype=np.float64)
        self.channels = tuple(channels)
        self.bins = bins
        shape = (len(DIRECTIONS), bins.count, self.orders.size, len(self.channels))
        self.count = np.zeros(shape[:2] + shape[3:], np.int64)
        self.rpm_sum = np.zeros(shape[:2] + shape[3:])
        self.vector_sum = np.zeros(shape, np.complex128)
        self.modulus_sum = np.zeros(shape)
        self.outside = 0
        self.phase_references: set[str] = set()

    def add(self, point: OrderPoint, channels: Iterable[str] | None = None,
            valid: ArrayLike | None = None) -> None:
        """
        Add one OrderPoint.

        ``channels`` names its amplitude columns (default: this store's);
        unknown names are ignored; ``valid`` (n_columns,) bool drops the
        columns of a sensor with bad data at that time.
        """
        self.add_points([point], channels, None if valid is None else np.asarray(valid)[None, :])

    def add_points(self, points: Sequence[OrderPoint], channels: Iterable[str] | None = None,
                   valid: ArrayLike | None = None) -> None:
        """
        Add OrderPoints ``points`` (list) at once, as :meth:`add` one by one.

        ``channels`` as in :meth:`add`; ``valid`` (n_points, n_columns) bool
        or None. The sums are accumulated in the points' order (np.add.at),
        so they equal those of :meth:`add`.
        """
        if not points:
            return
        names = self.channels if channels is None else tuple(channels)
        columns = [(k, self.channels.index(n)) for k, n in enumerate(names) if n in self.channels]
        speeds = [float(p.speed_rpm) for p in points]
        index = self.bins.index
        bins = np.array([index(rpm) for rpm in speeds], np.int64)
        inside = bins >= 0
        self.outside += int(np.count_nonzero(~inside))
        if not columns or not inside.any():
            return
        src, dst = (np.array(c) for c in zip(*columns))
        keep = np.ones((len(points), src.size), bool) if valid is None \
            else np.asarray(valid, bool)[:, src]
        keep &= inside[:, None]
        d = np.array([DIRECTIONS.index(p.direction) for p in points])[:, None]
        i = bins[:, None]
        amplitude = np.where(keep[:, None, :],
                             np.stack([p.amplitude for p in points])[:, :, src], 0.0)
        rpm = np.array(speeds, np.float64)[:, None]
        np.add.at(self.count, (d, i, dst[None, :]), keep.astype(np.int64))
        np.add.at(self.rpm_sum, (d, i, dst[None, :]), np.where(keep, rpm, 0.0))
        cells = (d[:, :, None], i[:, :, None], np.arange(self.orders.size)[None, :, None],
                 dst[None, None, :])
        np.add.at(self.vector_sum, cells, amplitude)
        np.add.at(self.modulus_sum, cells, np.abs(amplitude))
        self.phase_references.update(points[int(k)].phase_reference
                                     for k in np.flatnonzero(keep.any(axis=1)))

    def track(self, order: float, channel: str, directions: Iterable[str] = DIRECTIONS,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return (rpm, amplitude, vector) of one order track, sorted by speed.

        ``amplitude`` (k,) mean peak acceleration m/s^2 per occupied bin;
        ``vector`` (k,) complex mean (phase against the angle reference);
        ``directions`` which passes to merge (e.g. ('run-up',)).
        """
        j = int(np.argmin(np.abs(self.orders - float(order))))
        c = self.channels.index(channel)
        d = [DIRECTIONS.index(x) for x in directions]
        count = self.count[d, :, c].sum(axis=0)
        keep = count > 0
        n = count[keep]
        rpm = self.rpm_sum[d, :, c].sum(axis=0)[keep] / n
        amplitude = self.modulus_sum[d][:, :, j, c].sum(axis=0)[keep] / n
        vector = self.vector_sum[d][:, :, j, c].sum(axis=0)[keep] / n
        return rpm, amplitude, vector


class OrderSpectrumStore:
    """
    Mean order spectra per speed bin (an order map), bounded like OrderTrackStore.

    ``amplitude_sum`` (n_bins, n_orders, n_channels) and ``count`` (n_bins,)
    over all directions; :meth:`mean` gives (rpm (k,), amplitude (k, n_orders,
    n_channels)) of the occupied bins.
    """

    def __init__(self, channels: Iterable[str], bins: SpeedBins) -> None:
        """Accumulate the order spectra of ``channels`` in SpeedBins ``bins``."""
        self.channels = tuple(channels)
        self.bins = bins
        self.orders: np.ndarray | None = None
        self.count = np.zeros(bins.count, np.int64)
        self.amplitude_sum: np.ndarray | None = None

    def add(self, spectrum: OrderSpectrum, channels: Iterable[str] | None = None) -> None:
        """Add one OrderSpectrum (columns named by ``channels``, default this store's)."""
        i = int(self.bins.index(spectrum.speed_rpm))
        names = self.channels if channels is None else tuple(channels)
        if i < 0 or names != self.channels:
            return
        if self.amplitude_sum is None:
            self.orders = spectrum.orders
            self.amplitude_sum = np.zeros((self.bins.count,) + spectrum.amplitude.shape)
        if spectrum.amplitude.shape != self.amplitude_sum.shape[1:]:
            return
        self.count[i] += 1
        self.amplitude_sum[i] += spectrum.amplitude

    def mean(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (rpm (k,), amplitude (k, n_orders, n_channels)) of the occupied bins."""
        keep = self.count > 0
        if self.amplitude_sum is None or not keep.any():
            return np.zeros(0), np.zeros((0, 0, len(self.channels)))
        return self.bins.centres_rpm[keep], \
            self.amplitude_sum[keep] / self.count[keep][:, None, None]


def displacement_amplitude(rpm: ArrayLike, order: float, acceleration: ArrayLike) -> np.ndarray:
    """
    Return displacement amplitude (m peak) of an order's acceleration (m/s^2 peak).

    ``rpm`` (k,) reference speed; the order's angular frequency is
    order * rpm / RPM_PER_RAD_S.
    """
    omega = float(order) * np.asarray(rpm, dtype=np.float64) / RPM_PER_RAD_S
    return np.asarray(acceleration) / np.maximum(omega, 1e-12) ** 2
