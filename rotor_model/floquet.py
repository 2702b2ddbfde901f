"""
Floquet theory for linear time-periodic systems x' = A(t) x, A(t + T) = A(t).

The monodromy matrix Φ(T) (state transition over one period, Φ(0) = I) is
integrated with the fourth-order Magnus method on Gauss-Legendre points,
which is exact for constant A however long the step, so lightly damped
high-frequency modes of a reduced FE model do not force tiny steps; only the
periodic part of A sets the step. Its eigenvalues are the Floquet
multipliers ρ; characteristic exponents μ = ln(ρ)/T (1/s, imaginary part
defined modulo 2π/T). The motion is asymptotically stable when every
|ρ| < 1, i.e. every Re μ < 0.
"""
from dataclasses import dataclass
import math
from typing import Callable, Optional

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.errors import RotorModelError
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from threadpoolctl import ThreadpoolController

_GAUSS = 0.5 * (1.0 + np.array([-1.0, 1.0]) / math.sqrt(3.0))
_BLAS = ThreadpoolController()
# A(t): time (s) -> state matrix (n, n) of x' = A(t) x.
StateMatrix = Callable[[float], ArrayLike]


@dataclass
class FloquetResult:
    """
    Multipliers and exponents of one periodic system.

    ``monodromy`` (n, n); ``multipliers`` (n,) complex, sorted by decreasing
    modulus; ``exponents`` (n,) complex μ = ln ρ / T in 1/s, same order;
    ``period`` T in s.
    """

    period: float
    monodromy: np.ndarray
    multipliers: np.ndarray
    exponents: np.ndarray

    @property
    def spectral_radius(self) -> float:
        """Largest |ρ| (dimensionless); > 1 means growth."""
        return float(np.abs(self.multipliers[0]))

    @property
    def growth_rate(self) -> float:
        """Largest Re μ (1/s): the exponential growth rate of the fastest-growing solution."""
        return float(self.exponents.real.max())

    def is_stable(self, tolerance: float = 1e-9) -> bool:
        """Return True when every multiplier is inside the unit circle (up to ``tolerance``)."""
        return self.spectral_radius < 1.0 + tolerance


def monodromy_magnus(state_matrix: StateMatrix, period: float, steps: int) -> np.ndarray:
    """
    Monodromy matrix (n, n) by ``steps`` fourth-order Magnus steps over ``period`` (s).

    ``state_matrix(t)`` returns A(t), (n, n).
    """
    if steps < 1:
        raise RotorModelError(f'Floquet steps {steps}: need at least 1')
    h = period / steps
    phi: Optional[np.ndarray] = None
    # Threaded BLAS only slows the many small products and exponentials down.
    with _BLAS.limit(limits=1, user_api='blas'):
        for k in range(steps):
            a1 = np.asarray(state_matrix((k + _GAUSS[0]) * h))
            a2 = np.asarray(state_matrix((k + _GAUSS[1]) * h))
            omega = 0.5 * h * (a1 + a2) + (math.sqrt(3.0) / 12.0) * h * h * (a2 @ a1 - a1 @ a2)
            step = expm(omega)
            phi = step if phi is None else step @ phi
    assert phi is not None   # steps >= 1
    return phi


def monodromy_ivp(state_matrix: StateMatrix, period: float, rtol: float = 1e-10,
                  atol: float = 1e-12) -> np.ndarray:
    """
    Monodromy matrix (n, n) by adaptive scipy ``solve_ivp`` (DOP853) of Φ' = A Φ.

    The reference integration for checking :func:`monodromy_magnus`.
    """
    n = np.asarray(state_matrix(0.0)).shape[0]

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        return (np.asarray(state_matrix(t)) @ y.reshape(n, n)).ravel()

    sol = solve_ivp(rhs, (0.0, period), np.eye(n).ravel(), method='DOP853',
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RotorModelError(f'Floquet integration failed: {sol.message}')
    return sol.y[:, -1].reshape(n, n)


def floquet(state_matrix: StateMatrix, period: float, steps: int = 200,
            method: str = 'magnus') -> FloquetResult:
    """
    Floquet analysis of x' = A(t) x over one ``period`` T (s).

    ``state_matrix(t)`` -> A(t), (n, n); ``method`` 'magnus' (``steps``
    fixed steps) or 'ivp' (adaptive reference). Returns a :class:`FloquetResult`.
    """
    if not period > 0:
        raise RotorModelError(f'Floquet period {period} s must be positive')
    if method == 'magnus':
        phi = monodromy_magnus(state_matrix, period, int(steps))
    elif method == 'ivp':
        phi = monodromy_ivp(state_matrix, period)
    else:
        raise RotorModelError(f"Floquet method {method!r}: allowed 'magnus', 'ivp'")
    rho = np.linalg.eigvals(phi)
    order = np.argsort(-np.abs(rho), kind='stable')
    rho = rho[order]
    with np.errstate(divide='ignore'):
        mu = np.log(rho.astype(complex)) / period
    return FloquetResult(period=float(period), monodromy=phi, multipliers=rho, exponents=mu)
