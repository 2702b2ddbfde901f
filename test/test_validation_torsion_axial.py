"""
Validation of the rod and torsion parts of the shaft element, and of disk polar inertia.

Cases: the fixed-free axial bar (fixed = a stiff axial bearing), free-free
torsion of a shaft (no torsional support), and two inertias on a torsional
shaft (disks at both ends of a free shaft, exact solution with the shaft's
own distributed inertia). Each within 0.5 % on a fine mesh, with the error
falling on refinement at the linear element's second order.
"""
import math

from helpers import (
    assert_converges,
    Comparison,
    elastic_modes,
    FINE_MESH,
    MESHES,
    relative_errors,
    shaft_rig,
    STEEL,
    TOLERANCE_PCT,
)
import numpy as np
import pytest
from scipy.optimize import brentq

ROD_LENGTH, ROD_DIAMETER = 1.0, 0.05
AXIAL_STIFF = 1e14      # N/m at the fixed end: 1e-6 of the bar's EA/L, far below the mesh error
TORSION_LENGTH, TORSION_OUTER, TORSION_INNER = 1.0, 0.05, 0.03
# Two disks on a light shaft: polar inertias 64 and 32 times the shaft's own.
TWO_LENGTH, TWO_DIAMETER = 0.5, 0.03
TWO_INERTIAS = (0.02, 0.01)


def fixed_free_axial(n, length=ROD_LENGTH, material=STEEL):
    """Natural frequency (Hz) of axial mode ``n`` of a fixed-free bar: (2n-1) c / 4L."""
    return (2 * n - 1) * math.sqrt(material['E'] / material['density']) / (4 * length)


def free_free_torsion(n, length=TORSION_LENGTH, material=STEEL):
    """Natural frequency (Hz) of torsional mode ``n`` of a free-free shaft: n c_t / 2L."""
    return n * math.sqrt(material['G'] / material['density']) / (2 * length)


def shaft_polar_inertia(length, outer, inner=0.0, material=STEEL):
    """Polar mass moment of inertia of a uniform shaft (kg*m^2)."""
    return material['density'] * math.pi / 32 * (outer ** 4 - inner ** 4) * length


def two_inertia_torsion(j1, j2, length=TWO_LENGTH, outer=TWO_DIAMETER, material=STEEL):
    """
    First elastic torsional frequency (Hz) of disks j1, j2 (kg*m^2) on the ends of a shaft.

    Exact with the shaft's distributed inertia J_s: with mu_i = j_i / J_s and
    beta = omega L / c_t, (mu1 + mu2) beta cos beta + (1 - mu1 mu2 beta^2) sin beta = 0.
    Tends to the massless-shaft value sqrt(k_t (j1 + j2) / (j1 j2)) as J_s -> 0.
    """
    js = shaft_polar_inertia(length, outer, material=material)
    mu1, mu2 = j1 / js, j2 / js

    def equation(beta):
        return (mu1 + mu2) * beta * math.cos(beta) + (1 - mu1 * mu2 * beta ** 2) * math.sin(beta)

    grid = np.linspace(1e-6, math.pi, 20001)
    values = [equation(b) for b in grid]
    first = next(i for i in range(len(grid) - 1) if values[i] * values[i + 1] < 0)
    beta = brentq(equation, grid[first], grid[first + 1], xtol=1e-14)
    c_t = math.sqrt(material['G'] / material['density'])
    return beta * c_t / length / (2 * math.pi)


def two_inertia_lumped(j1, j2, length=TWO_LENGTH, outer=TWO_DIAMETER, material=STEEL):
    """Massless-shaft two-inertia frequency (Hz): sqrt(k_t (j1 + j2) / (j1 j2)) / 2 pi."""
    k_t = material['G'] * math.pi / 32 * outer ** 4 / length
    return math.sqrt(k_t * (j1 + j2) / (j1 * j2)) / (2 * math.pi)


def axial_frequencies(elements, count=3):
    """Our lowest ``count`` axial modes (Hz) of the fixed-free bar, (count,)."""
    bearing = {'name': 'fixed', 'at': 'shaft@start', 'k': {'xx': AXIAL_STIFF}}
    config = shaft_rig(ROD_LENGTH, ROD_DIAMETER, elements, bearings=[bearing])
    return np.array([m.frequency_hz for m in elastic_modes(config, 'axial')[:count]])


def torsion_frequencies(elements, count=3):
    """Our lowest ``count`` elastic torsional modes (Hz) of the free-free hollow shaft."""
    config = shaft_rig(TORSION_LENGTH, TORSION_OUTER, elements, inner_diameter=TORSION_INNER)
    return np.array([m.frequency_hz for m in elastic_modes(config, 'torsional')[:count]])


def two_inertia_frequency(elements):
    """Our first elastic torsional frequency (Hz) of the two-disk shaft."""
    disks = [{'name': f'j{i}', 'at': f'shaft@{end}', 'mass': 1.0, 'polar_inertia': j,
              'diametral_inertia': j / 2}
             for i, (end, j) in enumerate(zip(('start', 'end'), TWO_INERTIAS), start=1)]
    config = shaft_rig(TWO_LENGTH, TWO_DIAMETER, elements, disks=disks)
    return elastic_modes(config, 'torsional')[0].frequency_hz


def validation_rows():
    """Comparisons of the fine-mesh first modes for the README validation table."""
    mesh = f'{FINE_MESH} elements'
    return [
        Comparison('Fixed-free axial bar, mode 1', 'closed form', fixed_free_axial(1),
                   axial_frequencies(FINE_MESH, 1)[0], mesh),
        Comparison('Free-free torsion of a hollow shaft, mode 1', 'closed form',
                   free_free_torsion(1), torsion_frequencies(FINE_MESH, 1)[0], mesh),
        Comparison('Two inertias on a torsional shaft', 'closed form (with shaft inertia)',
                   two_inertia_torsion(*TWO_INERTIAS), two_inertia_frequency(FINE_MESH), mesh),
    ]


def test_fixed_free_axial_bar():
    """Axial modes 1-3 of a fixed-free bar within 0.5 % on 32 elements; second-order rate."""
    expected = [fixed_free_axial(n) for n in (1, 2, 3)]
    errors = [relative_errors(axial_frequencies(n), expected) for n in MESHES]
    assert np.all(100 * errors[-1] < TOLERANCE_PCT), errors[-1]
    assert_converges(errors, MESHES, min_order=1.8)


def test_free_free_torsion():
    """Torsional modes 1-3 of a free-free hollow shaft within 0.5 %; one rigid torsion mode."""
    expected = [free_free_torsion(n) for n in (1, 2, 3)]
    errors = [relative_errors(torsion_frequencies(n), expected) for n in MESHES]
    assert np.all(100 * errors[-1] < TOLERANCE_PCT), errors[-1]
    assert_converges(errors, MESHES, min_order=1.8)


def test_two_inertias_on_torsional_shaft():
    """First torsional mode of two disks on a shaft within 0.5 % of the exact solution."""
    expected = two_inertia_torsion(*TWO_INERTIAS)
    errors = [abs(two_inertia_frequency(n) / expected - 1) for n in MESHES]
    assert 100 * errors[-1] < TOLERANCE_PCT, errors
    assert np.all(np.diff(errors) < 0), errors
    # The light shaft makes the exact value close to the massless two-inertia formula.
    assert expected == pytest.approx(two_inertia_lumped(*TWO_INERTIAS), rel=0.01)
