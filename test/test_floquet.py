"""
Floquet analysis against the Mathieu equation and against time-integration growth.

The issue's multipliers (δ = 0.25, ε = 0.1 -> -1.367115, -0.731467) are those
of x'' + (δ + ε cos t) x = 0 over its period T = 2π (checked here): the
equivalent forms x'' + 4π²(δ + ε cos 2πt) x = 0 over T = 1 give the same.
"""
import math

import numpy as np
import pytest
from rotor_model.floquet import floquet
from rotor_model.harmonic_balance import PeriodicSystem
from scipy.integrate import solve_ivp
from scipy.optimize import brentq


def mathieu(delta, eps, zeta=0.0):
    """Mathieu system x'' + 2ζ x' + (δ + ε cos t) x = 0, ω = 1 rad/s."""
    one, zero = np.eye(1), np.zeros((1, 1))
    return PeriodicSystem(1.0, {0: (one, zero)}, {0: (2 * zeta * one, zero)},
                          {0: (delta * one, zero), 1: (eps * one, zero)})


@pytest.mark.parametrize('method', ['magnus', 'ivp'])
def test_mathieu_multipliers_of_the_issue(method):
    """δ = 0.25, ε = 0.1: multipliers -1.367115 and -0.731467 (product 1, no damping)."""
    system = mathieu(0.25, 0.1)
    assert system.coefficient_period == pytest.approx(2 * math.pi)
    result = floquet(system.state_matrix, system.coefficient_period, steps=400, method=method)
    np.testing.assert_allclose(result.multipliers.real, [-1.367115, -0.731467], atol=2e-6)
    np.testing.assert_allclose(result.multipliers.imag, 0.0, atol=1e-6)
    assert not result.is_stable()
    assert np.prod(result.multipliers).real == pytest.approx(1.0, abs=1e-8)
    # Exponents: Re μ = ln|ρ|/T, Im μ = 1/2 (half the excitation frequency).
    assert result.growth_rate == pytest.approx(math.log(1.367115) / (2 * math.pi), rel=1e-5)
    np.testing.assert_allclose(np.abs(result.exponents.imag), 0.5, atol=1e-9)


def test_time_scaled_mathieu_form_agrees():
    """The form x'' + 4π²(δ + ε cos 2πt) x = 0 over T = 1 has the same multipliers."""
    system = PeriodicSystem(2 * math.pi, {0: (np.eye(1), np.zeros((1, 1)))}, {},
                            {0: (4 * math.pi ** 2 * 0.25 * np.eye(1), np.zeros((1, 1))),
                             1: (4 * math.pi ** 2 * 0.1 * np.eye(1), np.zeros((1, 1)))})
    result = floquet(system.state_matrix, 1.0, steps=400)
    np.testing.assert_allclose(np.sort(result.multipliers.real), [-1.367115, -0.731467],
                               atol=2e-6)


def test_magnus_converges_at_fourth_order():
    """Halving the step cuts the multiplier error about 16 times."""
    system = mathieu(0.7, 0.4, zeta=0.02)
    exact = floquet(system.state_matrix, 2 * math.pi, method='ivp').multipliers
    errors = [np.max(np.abs(floquet(system.state_matrix, 2 * math.pi, steps=n).multipliers
                            - exact)) for n in (20, 40)]
    assert 10.0 < errors[0] / errors[1] < 24.0


def _boundary(eps, side):
    """δ on one side of the first instability tongue where the spectral radius is 1."""
    def radius(delta):
        system = mathieu(delta, eps)
        return floquet(system.state_matrix, 2 * math.pi, steps=60).spectral_radius - 1.0 - 1e-7
    centre = 0.25 - eps ** 2 / 8
    far = centre + side * 0.75 * eps
    return brentq(radius, centre, far, xtol=1e-8)


@pytest.mark.slow
def test_first_tongue_boundaries_match_perturbation_theory():
    """Transition curves δ = 1/4 ± ε/2 - ε²/8 + O(ε³) of x'' + (δ + ε cos t) x = 0."""
    eps = 0.1
    assert _boundary(eps, -1) == pytest.approx(0.25 - eps / 2 - eps ** 2 / 8, abs=2e-4)
    assert _boundary(eps, +1) == pytest.approx(0.25 + eps / 2 - eps ** 2 / 8, abs=2e-4)


def _integrated_growth(delta, eps, zeta, periods=30):
    """Growth rate (1/s) of |x| + |x'| from solve_ivp over ``periods`` periods."""
    def rhs(t, y):
        return [y[1], -2 * zeta * y[1] - (delta + eps * math.cos(t)) * y[0]]

    t_end = periods * 2 * math.pi
    sol = solve_ivp(rhs, (0.0, t_end), [1.0, 0.3], method='DOP853', rtol=1e-10, atol=1e-14,
                    t_eval=2 * math.pi * np.arange(periods - 10, periods + 1))
    size = np.log(np.hypot(sol.y[0], sol.y[1]))
    return (size[-1] - size[0]) / (10 * 2 * math.pi)


@pytest.mark.parametrize('delta', [0.12, 0.20, 0.25, 0.30, 0.33, 0.40])
def test_growth_rate_and_stability_match_time_integration(delta):
    """Inside the tongue Floquet Re μ equals the integrated growth; the verdicts agree."""
    eps, zeta = 0.2, 0.01
    system = mathieu(delta, eps, zeta)
    result = floquet(system.state_matrix, 2 * math.pi, steps=200)
    growth = _integrated_growth(delta, eps, zeta)
    assert (growth > 0) == (not result.is_stable())
    if not result.is_stable():
        # Outside the tongue the decaying motion beats, so only the sign is compared there.
        assert growth == pytest.approx(result.growth_rate, abs=2e-3)
