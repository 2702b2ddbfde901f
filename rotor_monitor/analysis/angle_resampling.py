"""
Resampling to the shaft-angle domain: pure functions on arrays (no ROS).

Resampling (Fyfe & Munck computed order tracking) is done by integrating
the signal over angle and differencing at a uniform angle grid of
``samples_per_rev`` bins per revolution: each angle sample is the mean of the
(linearly interpolated) signal over its bin. That box-car average follows
the speed, so it is an anti-alias filter tracking the orders (nulls on the
aliases of the low orders); its order response sinc(order/samples_per_rev)
(:func:`boxcar_gain`) is divided out of every order amplitude.
"""
import numpy as np
from numpy.typing import ArrayLike


def boxcar_gain(orders: ArrayLike, samples_per_rev: int) -> np.ndarray:
    """Return the order response sinc(order / samples_per_rev) (n_orders,) of the bin averages."""
    return np.sinc(np.asarray(orders, dtype=np.float64) / float(samples_per_rev))


def angle_integral(theta: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """
    Return the running integral of the signal over angle at the samples.

    ``theta`` (n,) increasing shaft angle (rad); ``samples`` (n, n_channels).
    Returns (n, n_channels) of the integral of the linearly interpolated
    signal (trapezoid), 0 at the first sample.
    """
    out = np.empty(samples.shape)
    out[0] = 0.0
    steps = out[1:]
    # In place, in the order of 0.5 * (a + b) * d_theta: one array instead of five.
    np.add(samples[1:], samples[:-1], out=steps)
    steps *= 0.5
    steps *= np.diff(theta)[:, None]
    np.cumsum(steps, axis=0, out=steps)
    return out


def integral_at(theta: np.ndarray, samples: np.ndarray, integral: np.ndarray,
                grid: np.ndarray) -> np.ndarray:
    """
    Evaluate the angle integral of a linearly interpolated signal at ``grid``.

    ``theta`` (n,), ``samples`` and ``integral`` (n, n_channels) as from
    :func:`angle_integral`; ``grid`` (m,) angles inside [theta[0], theta[-1]].
    Exact for the piecewise-linear signal (quadratic in each interval).
    """
    k = np.searchsorted(theta, grid, side='right') - 1
    np.clip(k, 0, theta.size - 2, out=k)
    start = theta[k]
    h = theta[k + 1] - start
    s = (grid - start)[:, None]
    # np.take: far cheaper than fancy indexing of rows. In place, in the order of
    # integral[k] + samples[k] * s + 0.5 * slope * s * s.
    at_k = np.take(samples, k, axis=0)
    slope = np.take(samples, k + 1, axis=0)
    slope -= at_k
    slope /= np.where(h > 0, h, 1.0)[:, None]
    out = np.take(integral, k, axis=0)
    at_k *= s
    out += at_k
    slope *= 0.5
    slope *= s
    slope *= s
    out += slope
    return out


def resample_to_angle(theta: np.ndarray, samples: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """
    Return the bin means (m - 1, n_channels) of the signal between consecutive ``grid`` angles.

    ``theta`` (n,) increasing shaft angle of each sample (rad), ``samples``
    (n, n_channels), ``grid`` (m,) increasing angles within the samples.
    """
    integral = angle_integral(theta, samples)
    at_grid = integral_at(theta, samples, integral, grid)
    return np.diff(at_grid, axis=0) / np.diff(grid)[:, None]
