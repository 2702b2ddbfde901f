"""
Periodic second-order systems and their steady state by harmonic balance (Hill's method).

A :class:`PeriodicSystem` is M(t) q'' + C(t) q' + K(t) q = F(t) whose
coefficients and force are finite Fourier series in a base angular
frequency ω (rad/s):

    M(t) = Σ_k M_k^c cos kωt + M_k^s sin kωt      (k = 0 is the constant part)

and likewise C, K (n, n) and F (n,). Eq. 5 of the report is the case
ω = Ω_0 with mass harmonics at k = 2 and forces at k = 1 (unbalance) and
k = 2n. Hill's method writes q = Σ_{m=-N..N} Q_m e^{imωt} and balances each
harmonic, giving one complex linear system of size (2N + 1)·n that couples
the harmonics through the periodic coefficients.
"""
from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.errors import RotorModelError


def _two_sided(series, k):
    """Complex coefficient of e^{ikωt} of a real series {k: (cos, sin)}."""
    if k == 0:
        cos, _ = series.get(0, (None, None))
        return None if cos is None else np.asarray(cos, dtype=complex)
    entry = series.get(abs(k))
    if entry is None:
        return None
    cos, sin = (np.asarray(part, dtype=float) for part in entry)
    return 0.5 * (cos - 1j * sin) if k > 0 else 0.5 * (cos + 1j * sin)


def _stack(series, shape):
    """(harmonics (n_k,), cos stack (n_k, *shape), sin stack (n_k, *shape)) of a series."""
    ks = sorted(series)
    if not ks:
        return np.zeros(1), np.zeros((1,) + shape), np.zeros((1,) + shape)
    return (np.array(ks, dtype=float), np.array([series[k][0] for k in ks], dtype=float),
            np.array([series[k][1] for k in ks], dtype=float))


def _evaluate(stacked, t, omega):
    ks, cos, sin = stacked
    phase = ks * (omega * t)
    return np.tensordot(np.cos(phase), cos, axes=1) + np.tensordot(np.sin(phase), sin, axes=1)


@dataclass
class PeriodicSystem:
    """
    M(t) q'' + C(t) q' + K(t) q = F(t), periodic with base angular frequency ω.

    ``mass``, ``damping``, ``stiffness``: dict harmonic k -> (cos (n, n),
    sin (n, n)); ``force``: dict k -> (cos (n,), sin (n,)); units those of
    the coordinates (SI for physical DOFs, modal for reduced ones).
    ``frequency`` ω in rad/s; the coefficient period is 2π/(ω·g) where g is
    the gcd of the coefficient harmonics (see :attr:`coefficient_period`).
    """

    frequency: float
    mass: dict
    damping: dict
    stiffness: dict
    force: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check shapes and that a constant mass exists."""
        if not self.frequency > 0:
            raise RotorModelError(f'base frequency {self.frequency} rad/s must be positive')
        if 0 not in self.mass:
            raise RotorModelError('periodic system: mass needs its constant part (harmonic 0)')
        n = np.asarray(self.mass[0][0]).shape[0]
        for label, series, shape in (('mass', self.mass, (n, n)),
                                     ('damping', self.damping, (n, n)),
                                     ('stiffness', self.stiffness, (n, n)),
                                     ('force', self.force, (n,))):
            for k, parts in series.items():
                if int(k) != k or k < 0 or len(parts) != 2:
                    raise RotorModelError(f'periodic system {label}: harmonic {k!r} must be an '
                                          'integer >= 0 with a (cos, sin) pair')
                for part in parts:
                    if np.shape(part) != shape:
                        raise RotorModelError(f'periodic system {label}[{k}]: shape '
                                              f'{np.shape(part)}, expected {shape}')

    @property
    def size(self) -> int:
        """Return the number of coordinates n."""
        return np.asarray(self.mass[0][0]).shape[0]

    @property
    def coefficient_period(self) -> float:
        """Period (s) of M, C, K (not of F): 2π / (ω · gcd of their nonzero harmonics)."""
        ks = [k for series in (self.mass, self.damping, self.stiffness) for k in series if k]
        g = math.gcd(*ks) if ks else 1
        return 2.0 * math.pi / (self.frequency * g)

    def _stacks(self):
        # Cached once: the series are not meant to change after construction.
        if not hasattr(self, '_cache'):
            n = self.size
            self._cache = tuple(_stack(s, shape) for s, shape in (
                (self.mass, (n, n)), (self.damping, (n, n)), (self.stiffness, (n, n)),
                (self.force, (n,))))
        return self._cache

    def matrices_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, C, K) at time ``t`` (s), each (n, n)."""
        m, c, k = (_evaluate(s, t, self.frequency) for s in self._stacks()[:3])
        return m, c, k

    def force_at(self, t: float) -> np.ndarray:
        """F(t), (n,)."""
        return _evaluate(self._stacks()[3], t, self.frequency)

    def state_matrix(self, t: float) -> np.ndarray:
        """First-order A(t) (2n, 2n) for x = [q, q'] of the homogeneous system."""
        m, c, k = self.matrices_at(t)
        n = self.size
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:] = -np.linalg.solve(m, np.hstack([k, c]))
        return a


@dataclass
class HarmonicResponse:
    """
    Steady-state periodic response q(t) = Re Σ_{k=0..N} Q_k e^{ikωt}.

    ``harmonics`` (N + 1, n) complex one-sided amplitudes (Q_0 real mean);
    ``frequency`` ω (rad/s).
    """

    frequency: float
    harmonics: np.ndarray

    def at(self, t: ArrayLike) -> np.ndarray:
        """Evaluate q at times ``t`` (n_t,) -> (n_t, n)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.arange(self.harmonics.shape[0])
        phase = np.exp(1j * self.frequency * np.outer(t, k))
        return (phase @ self.harmonics).real

    def amplitude(self, k: int) -> np.ndarray:
        """|Q_k| per coordinate, (n,): amplitude of harmonic k (k·ω rad/s)."""
        return np.abs(self.harmonics[k])


def hill_matrix(system: PeriodicSystem, harmonics: int) -> np.ndarray:
    """
    Hill (harmonic-balance) matrix, ((2N+1)·n, (2N+1)·n) complex, for N = ``harmonics``.

    Block (p, m) (p, m = -N..N) is Σ over coefficient harmonic j = p - m of
    M_j (-(mω)²) + C_j (imω) + K_j, acting on Q_m.
    """
    n, w = system.size, system.frequency
    size = 2 * harmonics + 1
    hill = np.zeros((size * n, size * n), dtype=complex)
    for p in range(-harmonics, harmonics + 1):
        for m in range(-harmonics, harmonics + 1):
            j = p - m
            block = np.zeros((n, n), dtype=complex)
            for series, factor in ((system.mass, -(m * w) ** 2), (system.damping, 1j * m * w),
                                   (system.stiffness, 1.0)):
                coeff = _two_sided(series, j)
                if coeff is not None:
                    block += factor * coeff
            r, c = (p + harmonics) * n, (m + harmonics) * n
            hill[r:r + n, c:c + n] = block
    return hill


def harmonic_balance(system: PeriodicSystem, harmonics: int) -> HarmonicResponse:
    """
    Steady-state response of ``system`` with harmonics 0..N (N = ``harmonics``) of ω.

    Returns :class:`HarmonicResponse`. The truncation keeps products of
    coefficient and response harmonics up to N; raise N until the highest
    kept harmonic is negligible. Raises :class:`RotorModelError` if the
    Hill matrix is singular (a free rigid-body mode under a constant force).
    """
    if harmonics < 0:
        raise RotorModelError(f'harmonics {harmonics}: must be >= 0')
    n = system.size
    hill = hill_matrix(system, harmonics)
    rhs = np.zeros((2 * harmonics + 1) * n, dtype=complex)
    for p in range(-harmonics, harmonics + 1):
        coeff = _two_sided(system.force, p)
        if coeff is not None:
            rhs[(p + harmonics) * n:(p + harmonics + 1) * n] = coeff
    try:
        q = np.linalg.solve(hill, rhs)
    except np.linalg.LinAlgError:
        raise RotorModelError('harmonic balance: Hill matrix is singular (an unrestrained '
                              'rigid-body mode, or a harmonic exactly at an undamped '
                              'natural frequency)') from None
    blocks = q.reshape(2 * harmonics + 1, n)
    one_sided = blocks[harmonics:].copy()
    one_sided[1:] *= 2.0
    one_sided[0] = one_sided[0].real
    return HarmonicResponse(frequency=system.frequency, harmonics=one_sided)


def fourier_series(values: ArrayLike,
                   harmonics: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """
    Real Fourier series {k: (cos, sin)} of samples over one period.

    ``values`` (n_s, ...) sampled at t_j = j·T/n_s, j = 0..n_s-1; returns
    harmonics 0..``harmonics`` of 2π/T with arrays shaped like ``values[0]``
    (harmonic 0: the mean, sin part zero). Needs n_s > 2·harmonics.
    """
    values = np.asarray(values, dtype=float)
    samples = values.shape[0]
    if samples <= 2 * harmonics:
        raise RotorModelError(f'fourier_series: {samples} samples cannot resolve '
                              f'{harmonics} harmonics (need more than {2 * harmonics})')
    spectrum = np.fft.rfft(values, axis=0) / samples
    series = {0: (spectrum[0].real, np.zeros_like(spectrum[0].real))}
    for k in range(1, harmonics + 1):
        series[k] = (2.0 * spectrum[k].real, -2.0 * spectrum[k].imag)
    return series
