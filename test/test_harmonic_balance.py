"""
Hill's method against direct time integration (scipy solve_ivp).

The small driveline is a drive inertia, a flexible shaft, a rigid misaligned
U-joint and a load on a second shaft: eliminating the joint makes the middle
inertia periodic, J1 + J2 h'(t)² (eq. 5's M_s, M_c and higher harmonics),
with the kinematic inertia torque as 2nΩ forcing and an extra 1x torque.
"""
import math

import numpy as np
import pytest
from rotor_model.errors import RotorModelError
from rotor_model.harmonic_balance import fourier_series, harmonic_balance, PeriodicSystem
from rotor_model.ujoint import CardanJoint, chain_kinematics
from scipy.integrate import solve_ivp

SPEED = 30.0                     # rad/s drive speed Ω_0
J0, J1, J2, J3 = 2.0, 0.05, 0.05, 0.4       # kg m²
K0, K1, K2 = 3000.0, 900.0, 400.0           # N m/rad; K0 = the dyno speed loop to ground
C0, C_SHAFT = 40.0, 2.0                      # N m s/rad: speed loop, each shaft


def driveline(beta, harmonics=6):
    """Build the periodic system (ω = Ω_0) of the driveline [φ0, φ1, φ3], rigid joint."""
    samples = 64
    theta = np.arange(samples) * 2 * math.pi / samples    # one drive revolution
    _, ratio, accel = chain_kinematics(theta, [CardanJoint(beta)], drive_speed=SPEED)
    h = ratio[1]                                          # φ2 = h φ1
    hdot = accel[1] / SPEED                             # dh/dt (1/s)
    series_h = fourier_series(h, 2 * harmonics)
    hddot = np.zeros(samples)
    t = theta / SPEED
    for k, (c, s) in series_h.items():
        w = k * SPEED
        hddot += -w * w * (c * np.cos(w * t) + s * np.sin(w * t))
    m = np.zeros((samples, 3, 3))
    c = np.zeros((samples, 3, 3))
    k = np.zeros((samples, 3, 3))
    f = np.zeros((samples, 3))
    for j in range(samples):
        m[j] = np.diag([J0, J1 + J2 * h[j] ** 2, J3])
        c[j] = C_SHAFT * np.array([[1, -1, 0], [-1, 1 + h[j] ** 2, -h[j]], [0, -h[j], 1]])
        c[j, 0, 0] += C0
        c[j, 1, 1] += 2 * J2 * h[j] * hdot[j]
        k[j] = np.array([[K0 + K1, -K1, 0], [-K1, K1 + K2 * h[j] ** 2, -K2 * h[j]],
                         [0, -K2 * h[j], K2]])
        k[j, 1, 1] += J2 * h[j] * hddot[j] + C_SHAFT * h[j] * hdot[j]
        k[j, 2, 1] -= C_SHAFT * hdot[j]
        # Kinematic inertia torque of the segment after the joint (φ2 and φ3 turn at h Ω_0).
        f[j] = [0.0, -J2 * h[j] * hdot[j] * SPEED, -J3 * hdot[j] * SPEED]
        f[j] += [2.0 * math.cos(theta[j]), 0.0, 0.0]        # a 1x torque on the drive
    return PeriodicSystem(SPEED, fourier_series(m, harmonics), fourier_series(c, harmonics),
                          fourier_series(k, harmonics), fourier_series(f, harmonics))


def steady_state_by_integration(system, periods=60):
    """Last drive revolution of solve_ivp from rest, (n_t, 3) on t_eval."""
    n = system.size

    def rhs(t, y):
        m, c, k = system.matrices_at(t)
        acc = np.linalg.solve(m, system.force_at(t) - c @ y[n:] - k @ y[:n])
        return np.concatenate([y[n:], acc])

    period = 2 * math.pi / SPEED
    t_eval = (periods - 1) * period + np.linspace(0, period, 97)
    sol = solve_ivp(rhs, (0.0, periods * period), np.zeros(2 * n), method='DOP853',
                    rtol=1e-9, atol=1e-12, t_eval=t_eval)
    return sol.t, sol.y[:n].T


@pytest.mark.slow
def test_hill_matches_solve_ivp_to_one_percent():
    """Harmonic balance (N = 6) equals the integrated steady state within 1 % of its peak."""
    system = driveline(math.radians(20.0))
    assert 2 in system.mass and np.max(np.abs(system.mass[2][0])) > 1e-3
    response = harmonic_balance(system, harmonics=6)
    t, q = steady_state_by_integration(system)
    q_hb = response.at(t)
    twist = np.column_stack([q[:, 1] - q[:, 0], q[:, 2] - q[:, 1]])
    twist_hb = np.column_stack([q_hb[:, 1] - q_hb[:, 0], q_hb[:, 2] - q_hb[:, 1]])
    peak = np.max(np.abs(twist), axis=0)
    assert np.all(peak > 1e-5)
    assert np.all(np.max(np.abs(twist - twist_hb), axis=0) < 0.01 * peak)


def test_constant_coefficients_reduce_to_frequency_response():
    """No periodic terms: each harmonic is the FRF (K - k²ω²M + ikωC)⁻¹ F_k."""
    m, c, k = np.diag([1.0, 2.0]), np.array([[0.3, 0], [0, 0.1]]), np.array([[50., -20],
                                                                             [-20, 40]])
    f1, f3 = np.array([1.0, 0.0]), np.array([0.0, 0.5])
    system = PeriodicSystem(2.0, {0: (m, 0 * m)}, {0: (c, 0 * c)}, {0: (k, 0 * k)},
                            {1: (f1, 0 * f1), 3: (0 * f3, f3)})
    response = harmonic_balance(system, harmonics=4)
    expected1 = np.linalg.solve(k - 4.0 * m + 2j * c, f1)
    expected3 = np.linalg.solve(k - 36.0 * m + 6j * c, -1j * f3)
    np.testing.assert_allclose(response.harmonics[1], expected1, rtol=1e-12)
    np.testing.assert_allclose(response.harmonics[3], expected3, rtol=1e-12)
    np.testing.assert_allclose(response.harmonics[[0, 2, 4]], 0.0, atol=1e-15)


def test_truncation_converges():
    """Raising the harmonic count changes the 2x response less and less (parametric coupling)."""
    system = driveline(math.radians(20.0))
    amp = [harmonic_balance(system, n).amplitude(2)[2] for n in (2, 4, 6)]
    assert abs(amp[2] - amp[1]) < 0.1 * abs(amp[1] - amp[0]) + 1e-15


def test_singular_hill_matrix_is_reported():
    """An unrestrained mode under a constant force is an error, not garbage."""
    one, zero = np.eye(1), np.zeros((1, 1))
    system = PeriodicSystem(1.0, {0: (one, zero)}, {}, {}, {0: (np.ones(1), np.zeros(1))})
    with pytest.raises(RotorModelError, match='singular'):
        harmonic_balance(system, 2)


def test_bad_shapes_are_reported():
    """A coefficient of the wrong shape names the series and harmonic."""
    one, zero = np.eye(2), np.zeros((2, 2))
    with pytest.raises(RotorModelError, match=r'stiffness\[2\]'):
        PeriodicSystem(1.0, {0: (one, zero)}, {}, {2: (np.eye(3), np.eye(3))})
