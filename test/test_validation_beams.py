"""
Validation of the bending element against closed-form beam solutions.

Cases: pinned-pinned and free-free Euler-Bernoulli beams (with the rotary
inertia the element always carries, i.e. Rayleigh beams), the spinning
pinned-pinned Rayleigh beam (forward/backward split from gyroscopics) and the
pinned-pinned Timoshenko beam with Cowper's shear coefficient of a hollow
circular section. Each is checked to 0.5 % on a fine mesh, and the error must
fall with every mesh refinement at the rate the element promises.

Pinned = a stiff bearing on y and z only; free = no bearings. Rigs are built
as config dicts through ``rotor_model.config.load_config``; the rig dicts, mode
selection and result rows the validation tests share are in ``test/helpers.py``.
"""
import math

from helpers import (
    assert_converges,
    Comparison,
    elastic_modes,
    FINE_MESH,
    MESHES,
    relative_errors,
    section,
    shaft_rig,
    STEEL,
    STIFF,
    TOLERANCE_PCT,
)
import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.config import load_config
from rotor_model.modal import modes
from scipy.optimize import brentq

# Slender solid beam for the Euler-Bernoulli cases: L/d = 50.
EB_LENGTH, EB_DIAMETER = 1.0, 0.02
# Stocky solid beam for the spinning Rayleigh case: L/d = 10, spun far past its criticals.
SPIN_LENGTH, SPIN_DIAMETER, SPIN_SPEED = 1.0, 0.1, 1.0e4
# Stocky hollow tube for the Timoshenko case: L/d = 6, bore 60 %.
TIM_LENGTH, TIM_OUTER, TIM_INNER = 0.6, 0.1, 0.06


def pinned_ends(stiffness=STIFF):
    """Bearing dicts pinning both shaft ends laterally (y and z only)."""
    return [{'name': name, 'at': f'shaft@{end}', 'k': {'yy': stiffness, 'zz': stiffness}}
            for name, end in (('left', 'start'), ('right', 'end'))]


def paired(values):
    """Each value twice: the closed form of a mode pair of an axisymmetric rotor."""
    return np.repeat(np.asarray(values, dtype=float), 2)


def pinned_rayleigh(length, outer, inner, n, material=STEEL):
    """
    Natural frequency (Hz) of mode ``n`` of a pinned-pinned Rayleigh beam.

    EI k^4 = omega^2 rho (A + I k^2), k = n pi / L (Euler-Bernoulli plus rotary inertia).
    """
    area, inertia = section(outer, inner)
    k = n * math.pi / length
    omega2 = material['E'] * inertia * k ** 4 / (material['density'] * (area + inertia * k ** 2))
    return math.sqrt(omega2) / (2 * math.pi)


def _free_free_determinant(omega, length, area, inertia, material):
    """Frequency determinant of the free-free Rayleigh beam (dimensionless)."""
    ei = material['E'] * inertia
    p = material['density'] * area * omega ** 2 / ei
    q = material['density'] * inertia * omega ** 2 / ei
    root = math.sqrt(q * q + 4 * p)
    a = math.sqrt((root - q) / 2)
    b = math.sqrt((root + q) / 2)
    ch, sh = math.cosh(a * length), math.sinh(a * length)
    c, s = math.cos(b * length), math.sin(b * length)
    # W = A cosh ax + B sinh ax + C cos bx + D sin bx; free ends: W'' = 0 and
    # W''' + q W' = 0 (the Rayleigh shear force), with a^3 + q a = a b^2, b^3 - q b = b a^2.
    matrix = np.array([
        [a * a, 0.0, -b * b, 0.0],
        [0.0, a * b * b, 0.0, -b * a * a],
        [a * a * ch, a * a * sh, -b * b * c, -b * b * s],
        [a * b * b * sh, a * b * b * ch, b * a * a * s, -b * a * a * c],
    ])
    return np.linalg.det(matrix) / (ch * (a * b) ** 3)


def free_free_rayleigh(length, outer, count, material=STEEL):
    """
    Lowest ``count`` elastic natural frequencies (Hz) of a free-free Rayleigh beam.

    Roots of the exact frequency determinant (``cosh bL cos bL = 1`` in the
    Euler-Bernoulli limit), bracketed on a fine grid and refined by brentq.
    """
    area, inertia = section(outer)
    scale = math.sqrt(material['E'] * inertia / (material['density'] * area)) / length ** 2
    grid = scale * np.linspace(2.0, (count + 1.6) * math.pi, 400 * count) ** 2
    det = [_free_free_determinant(w, length, area, inertia, material) for w in grid]
    roots = [brentq(_free_free_determinant, grid[i], grid[i + 1],
                    args=(length, area, inertia, material), xtol=1e-12, rtol=1e-14)
             for i in range(len(grid) - 1) if det[i] * det[i + 1] < 0]
    return np.array(roots[:count]) / (2 * math.pi)


def spinning_rayleigh(length, outer, n, speed, material=STEEL):
    """
    (backward, forward) frequencies (Hz) of mode ``n`` of a spinning pinned-pinned Rayleigh beam.

    rho (A + I k^2) omega^2 -/+ 2 rho I Omega k^2 omega - EI k^4 = 0 (polar
    inertia per length = 2 rho I); forward whirl is the + root.
    """
    area, inertia = section(outer)
    rho, k = material['density'], n * math.pi / length
    mass = rho * (area + inertia * k ** 2)
    gyro = rho * inertia * speed * k ** 2
    root = math.sqrt(gyro ** 2 + mass * material['E'] * inertia * k ** 4)
    return (root - gyro) / mass / (2 * math.pi), (root + gyro) / mass / (2 * math.pi)


def cowper(poisson, inner, outer):
    """Cowper's shear coefficient of a hollow circular section (dimensionless)."""
    m2 = (inner / outer) ** 2
    return 6 * (1 + poisson) * (1 + m2) ** 2 / ((7 + 6 * poisson) * (1 + m2) ** 2
                                                + (20 + 12 * poisson) * m2)


def pinned_timoshenko(length, outer, inner, n, material=STEEL):
    """
    Bending natural frequency (Hz) of mode ``n`` of a pinned-pinned Timoshenko beam.

    Lower root of (rho^2 I / kappa G) w^4 - rho (A + I k^2 (1 + E / kappa G)) w^2
    + EI k^4 = 0, with Cowper's kappa for the hollow section.
    """
    area, inertia = section(outer, inner)
    e, g, rho = material['E'], material['G'], material['density']
    kappa = cowper(e / (2 * g) - 1, inner, outer)
    k = n * math.pi / length
    a = rho * rho * inertia / (kappa * g)
    b = rho * (area + inertia * k ** 2 * (1 + e / (kappa * g)))
    c = e * inertia * k ** 4
    omega2 = (b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    return math.sqrt(omega2) / (2 * math.pi)


def pinned_eb_frequencies(elements, count=3):
    """Our lowest ``count`` lateral mode pairs (Hz) of the pinned-pinned EB beam, (2*count,)."""
    config = shaft_rig(EB_LENGTH, EB_DIAMETER, elements, bearings=pinned_ends())
    found = elastic_modes(config, 'lateral', count=4 * count + 4)
    return np.array([m.frequency_hz for m in found[:2 * count]])


def free_free_eb_frequencies(elements, count=3):
    """Our lowest ``count`` lateral elastic mode pairs (Hz) of the free-free EB beam."""
    config = shaft_rig(EB_LENGTH, EB_DIAMETER, elements)
    found = elastic_modes(config, 'lateral', count=6 + 4 * count + 4)
    return np.array([m.frequency_hz for m in found[:2 * count]])


def spinning_modes(elements, count=3):
    """Our lowest ``count`` lateral (backward, forward) pairs at SPIN_SPEED: list of Mode pairs."""
    config = shaft_rig(SPIN_LENGTH, SPIN_DIAMETER, elements, bearings=pinned_ends())
    found = elastic_modes(config, 'lateral', speed=SPIN_SPEED, count=8 * count)
    return [tuple(found[2 * i:2 * i + 2]) for i in range(count)]


def timoshenko_frequencies(elements, beam='timoshenko', count=3):
    """Our lowest ``count`` lateral mode pairs (Hz) of the pinned-pinned hollow tube."""
    config = shaft_rig(TIM_LENGTH, TIM_OUTER, elements, inner_diameter=TIM_INNER, beam=beam,
                       bearings=pinned_ends())
    found = elastic_modes(config, 'lateral', count=4 * count + 8)
    return np.array([m.frequency_hz for m in found[:2 * count]])


def validation_rows():
    """Comparisons of the fine-mesh first modes for the README validation table."""
    mesh = f'{FINE_MESH} elements'
    rows = [
        Comparison('Pinned-pinned Euler-Bernoulli beam, mode 1', 'closed form (with rotary '
                   'inertia)', pinned_rayleigh(EB_LENGTH, EB_DIAMETER, 0.0, 1),
                   pinned_eb_frequencies(FINE_MESH, 1)[0], mesh),
        Comparison('Free-free Euler-Bernoulli beam, mode 1', 'frequency equation (with '
                   'rotary inertia)', free_free_rayleigh(EB_LENGTH, EB_DIAMETER, 1)[0],
                   free_free_eb_frequencies(FINE_MESH, 1)[0], mesh),
    ]
    backward, forward = spinning_rayleigh(SPIN_LENGTH, SPIN_DIAMETER, 1, SPIN_SPEED)
    ours = spinning_modes(FINE_MESH, 1)[0]
    rpm = SPIN_SPEED * 30 / math.pi
    rows += [
        Comparison(f'Spinning Rayleigh beam, mode 1 backward @ {rpm:.0f} rpm', 'closed form',
                   backward, ours[0].frequency_hz, mesh),
        Comparison(f'Spinning Rayleigh beam, mode 1 forward @ {rpm:.0f} rpm', 'closed form',
                   forward, ours[1].frequency_hz, mesh),
        Comparison('Spinning Rayleigh beam, mode 1 forward-backward split', 'closed form',
                   forward - backward, ours[1].frequency_hz - ours[0].frequency_hz, mesh),
        Comparison('Pinned-pinned Timoshenko hollow tube, mode 1', 'closed form (Cowper '
                   'kappa)', pinned_timoshenko(TIM_LENGTH, TIM_OUTER, TIM_INNER, 1),
                   timoshenko_frequencies(FINE_MESH, count=1)[0], mesh),
    ]
    return rows


def test_pinned_pinned_euler_bernoulli():
    """Modes 1-3 (both planes) within 0.5 % on 32 elements; error falls at order >= 3."""
    expected = paired([pinned_rayleigh(EB_LENGTH, EB_DIAMETER, 0.0, n) for n in (1, 2, 3)])
    errors = [relative_errors(pinned_eb_frequencies(n), expected) for n in MESHES]
    assert np.all(100 * errors[-1] < TOLERANCE_PCT), errors[-1]
    assert_converges(errors, MESHES, min_order=3.0)


def test_free_free_euler_bernoulli():
    """Elastic modes 1-3 of a free-free beam within 0.5 %; its six rigid modes are flagged."""
    expected = paired(free_free_rayleigh(EB_LENGTH, EB_DIAMETER, 3))
    errors = [relative_errors(free_free_eb_frequencies(n), expected) for n in MESHES]
    assert np.all(100 * errors[-1] < TOLERANCE_PCT), errors[-1]
    assert_converges(errors, MESHES, min_order=3.0)
    found = modes(build_model(load_config(shaft_rig(EB_LENGTH, EB_DIAMETER, 8))))
    rigid = [m for m in found if m.is_rigid]
    assert len(rigid) == 6, [(m.frequency_hz, m.family) for m in found[:8]]
    assert all(m.family == 'rigid' for m in rigid)


def test_free_free_closed_form_reduces_to_euler_bernoulli():
    """The free-free frequency equation tends to Euler-Bernoulli's beta L = 4.7300, 7.8532, ..."""
    thin = 1e-4
    scale = math.sqrt(STEEL['E'] * thin ** 2 / 16 / STEEL['density']) / (2 * math.pi)
    beta_l = np.array([4.730040745, 7.853204624, 10.995607838])
    np.testing.assert_allclose(free_free_rayleigh(1.0, thin, 3), scale * beta_l ** 2, rtol=1e-6)


def test_spinning_rayleigh_forward_backward_split():
    """
    Backward/forward pairs 1-3 at 1e4 rad/s: each within 0.5 %, the split within 1 %.

    The higher root of each pair must be labelled forward whirl, the lower
    backward, and the error must fall with refinement.
    """
    expected = [spinning_rayleigh(SPIN_LENGTH, SPIN_DIAMETER, n, SPIN_SPEED) for n in (1, 2, 3)]
    errors = []
    for elements in MESHES:
        pairs = spinning_modes(elements)
        measured = [m.frequency_hz for pair in pairs for m in pair]
        errors.append(relative_errors(measured, np.ravel(expected)))
    assert np.all(100 * errors[-1] < TOLERANCE_PCT), errors[-1]
    assert_converges(errors, MESHES, min_order=3.0)
    for (backward, forward), (b_mode, f_mode) in zip(expected, spinning_modes(FINE_MESH)):
        assert (b_mode.whirl, f_mode.whirl) == ('backward', 'forward')
        split = f_mode.frequency_hz - b_mode.frequency_hz
        assert split == pytest.approx(forward - backward, rel=0.01)
        # The split is a gyroscopic effect far above the solver noise: 5 % of the frequency.
        assert split > 0.05 * b_mode.frequency_hz


def test_timoshenko_pinned_pinned_hollow():
    """
    Modes 1-3 of a hollow L/d = 6 tube within 0.5 % of Timoshenko's solution.

    The Euler-Bernoulli option must miss mode 1 by more than 2 % (shear is
    what the case tests), and the Timoshenko error falls with refinement.
    """
    expected = paired([pinned_timoshenko(TIM_LENGTH, TIM_OUTER, TIM_INNER, n) for n in (1, 2, 3)])
    errors = [relative_errors(timoshenko_frequencies(n), expected) for n in MESHES]
    assert np.all(100 * errors[-1] < TOLERANCE_PCT), errors[-1]
    assert_converges(errors, MESHES, min_order=1.5)
    euler = timoshenko_frequencies(FINE_MESH, beam='euler-bernoulli', count=1)
    assert euler[0] > 1.02 * expected[0]


def test_cowper_coefficient_values():
    """Cowper's kappa: 6(1+nu)/(7+6nu) for a solid section, -> 2(1+nu)/(4+3nu) for a thin tube."""
    nu = 0.3
    assert cowper(nu, 0.0, 1.0) == pytest.approx(6 * (1 + nu) / (7 + 6 * nu))
    assert cowper(nu, 1.0 - 1e-9, 1.0) == pytest.approx(2 * (1 + nu) / (4 + 3 * nu), rel=1e-6)
