"""
Lumped stiffness of driveline couplings and engine mounts from their geometry.

Pure functions of SI floats implement the report's closed forms (eqs. 7-10,
fig. 6) and, for bonded rubber bushings, the plane-strain elasticity solution
as a selectable alternative to the printed radial formula
(``geometry.radial_model``); :func:`coupling_matrix`, :func:`mount_matrix` and
:func:`derived_stiffness` are the hooks the assembly and ``rotor-model
validate`` call with a coupling or mount config whose ``model`` names one of
:data:`COUPLING_MODELS` or :data:`MOUNT_MODELS`.

Units: lengths m, moduli Pa, translational stiffness N/m, rotational
stiffness N*m/rad, cross stiffness k_rθ N (= N*m/m), angles rad.

DOF order of a 6x6 block is the node order of eq. 1, [v, θz, w, θy, u, φ],
i.e. directions [y, rz, z, ry, x, rx]; a coupling's 12x12 is over
[node_a (6), node_b (6)].
"""
from dataclasses import dataclass
import math
from typing import Any, Mapping, Optional, TYPE_CHECKING, Union

import numpy as np
from rotor_model.errors import RotorModelError
from rotor_model.units import parse_quantity
from scipy.optimize import brentq

if TYPE_CHECKING:   # annotations only: config does not import this module's users
    from rotor_model.config import Coupling, Material, Mount, RigConfig

    # A part as config holds it, or as the raw mapping of a YAML document.
    Part = Union[Coupling, Mount, Mapping[str, Any]]

DIRECTIONS = ('y', 'rz', 'z', 'ry', 'x', 'rx')
STIFFNESS_UNITS = {
    'torsional': 'N*m/rad', 'radial': 'N/m', 'angular': 'N*m/rad', 'axial': 'N/m',
    'radial_angular': 'N', 'mesh': 'N/m', 'ratio': '', 'speed_ratio': '',
    'y': 'N/m', 'z': 'N/m', 'x': 'N/m', 'rz': 'N*m/rad', 'ry': 'N*m/rad', 'rx': 'N*m/rad',
}
# A U-joint is stiff in torsion, axially and radially; these penalty values
# sit orders of magnitude above any driveline shaft element (12EI/L^3 of a
# 50 mm shaft on 30 mm elements is ~1e9 N/m) yet keep the eigenproblem well
# conditioned in double precision.
RIGID_TRANSLATIONAL = 1.0e10
RIGID_ROTATIONAL = 1.0e8
# Energy-method shear form factor of a solid circular section (eq. 10-b).
SOLID_CIRCLE_SHEAR_FORM_FACTOR = 10.0 / 9.0


def _bushing_radial_denominator(radius_ratio):
    return math.log(radius_ratio) - 2.0 * (radius_ratio ** 2 - 1.0) / radius_ratio ** 2


# Below this Ro/Ri the printed eq. 8 / 9-a radial denominator
# ln(Ro/Ri) - 2(Ro^2 - Ri^2)/Ro^2 is zero or negative.
BUSHING_RADIAL_MIN_RATIO = brentq(_bushing_radial_denominator, 2.0, 20.0, xtol=1e-12)


@dataclass(frozen=True)
class AxisymmetricStiffness:
    """
    Stiffness of an axisymmetric coupling element about its own axis.

    ``torsional`` and ``angular`` in N*m/rad, ``radial`` and ``axial`` in N/m;
    ``radial_angular`` (N) is the k_rθ coupling term of eq. 10 (0 for the
    zero-length couplings of eqs. 7-9).
    """

    torsional: float
    radial: float
    angular: float
    axial: float
    radial_angular: float = 0.0

    def matrix(self) -> np.ndarray:
        """
        Return the 6x6 element stiffness in [v, θz, w, θy, u, φ] (eq. 10-a layout).

        The element runs along +x from its grounded end to the loaded end.
        """
        k = np.diag([self.radial, self.angular, self.radial, self.angular,
                     self.axial, self.torsional]).astype(float)
        k[0, 1] = k[1, 0] = -self.radial_angular
        k[2, 3] = k[3, 2] = self.radial_angular
        return k

    def as_dict(self) -> dict[str, float]:
        """Return the terms as a name -> SI value dict."""
        terms = {'torsional': self.torsional, 'radial': self.radial,
                 'angular': self.angular, 'axial': self.axial}
        if self.radial_angular:
            terms['radial_angular'] = self.radial_angular
        return terms


def _check_annulus(part, outer_radius, inner_radius, length, allow_solid=False):
    if length <= 0.0:
        raise RotorModelError(f'{part}: length must be > 0 m, got {length:g} m')
    inner_ok = inner_radius >= 0.0 if allow_solid else inner_radius > 0.0
    if not inner_ok or outer_radius <= inner_radius:
        allowed = '0 <= inner_radius' if allow_solid else '0 < inner_radius'
        raise RotorModelError(
            f'{part}: needs {allowed} < outer_radius, got inner_radius {inner_radius:g} m, '
            f'outer_radius {outer_radius:g} m')


def bushing_radial_stiffness(E: float, outer_radius: float, inner_radius: float, length: float,
                             part: str = 'bushing', equation: str = '8') -> float:
    """
    Radial stiffness k_r (N/m) of a bonded rubber bushing, eqs. 8 and 9-a.

    k_r = 2πE·L / (ln(Ro/Ri) − 2(Ro² − Ri²)/Ro²). As printed, the denominator
    is positive only for Ro/Ri > :data:`BUSHING_RADIAL_MIN_RATIO` (7.102); for
    smaller ratios (most catalogue bushings) it is zero or negative and
    :class:`RotorModelError` is raised rather than returning an infinite or
    negative stiffness.
    """
    ratio = outer_radius / inner_radius
    denominator = _bushing_radial_denominator(ratio)
    if ratio <= BUSHING_RADIAL_MIN_RATIO or denominator <= 0.0:
        raise RotorModelError(
            f'{part}: eq. {equation} k_r = 2*pi*E*L/(ln(Ro/Ri) - 2(Ro^2-Ri^2)/Ro^2) holds only '
            f'for Ro/Ri > {BUSHING_RADIAL_MIN_RATIO:.4f} (its denominator is <= 0 below that); '
            f'got Ro/Ri = {ratio:.4g} (outer_radius {outer_radius:g} m, inner_radius '
            f'{inner_radius:g} m). Give geometry.radial_stiffness (measured or FEA) to replace '
            f'k_r, or use model: explicit')
    return 2.0 * math.pi * E * length / denominator


def bushing_radial_stiffness_elasticity(G: float, outer_radius: float, inner_radius: float,
                                        length: float) -> float:
    """
    Radial stiffness k_r (N/m) of a long bonded incompressible rubber bush, plane strain.

    k_r = 4πG·L / (ln β − (β² − 1)/(β² + 1)), β = Ro/Ri: the elasticity
    solution for a rigid core displaced inside a bonded rigid sleeve (the
    Stokes-type stream function f(r) sinθ, f = A r³ + B r ln r + C r + D/r;
    Adkins & Gent 1954). Positive for every Ro > Ri, unlike eqs. 8 / 9-a as
    printed, and about 4x softer than them at β = 12.5. G in Pa, m.
    """
    beta2 = (outer_radius / inner_radius) ** 2
    return 4.0 * math.pi * G * length / (math.log(outer_radius / inner_radius)
                                         - (beta2 - 1.0) / (beta2 + 1.0))


RADIAL_MODELS = ('report', 'elasticity')
# validate warns when the two radial models differ by more than this factor.
RADIAL_MODEL_WARN_RATIO = 2.0


def _bushing_radial(E: float, G: float, outer_radius: float, inner_radius: float, length: float,
                    radial_model: str, part: str, equation: str) -> float:
    """k_r of a bushing by ``radial_model`` ('report': eqs. 8 / 9-a; 'elasticity')."""
    if radial_model == 'elasticity':
        return bushing_radial_stiffness_elasticity(G, outer_radius, inner_radius, length)
    return bushing_radial_stiffness(E, outer_radius, inner_radius, length, part, equation)


def cylindrical_bushing_axial_stiffness(G: float, outer_radius: float, inner_radius: float,
                                        length: float) -> float:
    """
    Axial (shear) stiffness k_a (N/m) of a bonded rubber bushing, eq. 9-b.

    k_a = 2πG·L³ / (L² ln(Ro/Ri) + 3/8 · [(Ro² − Ri²)² − 4Ro²Ri² ln²(Ro/Ri)] / (Ro² − Ri²)).
    The printed ``log(Ro/Ri)^2`` is read as the square of the natural log:
    with that reading the bracket is positive for every Ro > Ri (since
    Ro² − Ri² > 2RoRi ln(Ro/Ri)), whereas ln((Ro/Ri)²) would make it negative
    for thin walls. Long bushings (L → ∞) tend to the classic 2πGL/ln(Ro/Ri).
    """
    log_ratio = math.log(outer_radius / inner_radius)
    annulus = outer_radius ** 2 - inner_radius ** 2
    bending = 0.375 * (annulus ** 2 - 4.0 * outer_radius ** 2 * inner_radius ** 2
                       * log_ratio ** 2) / annulus
    return 2.0 * math.pi * G * length ** 3 / (length ** 2 * log_ratio + bending)


def torsional_isolator_stiffness(E: float, G: float, outer_radius: float, inner_radius: float,
                                 length: float, radial: Optional[float] = None,
                                 axial: Optional[float] = None, part: str = 'torsional isolator',
                                 radial_model: str = 'report') -> 'AxisymmetricStiffness':
    """
    Elastomeric bushing-type torsional isolator (fig. 9), eq. 8.

    k_t = 2πG·L_o·Ro² / ln(Ro/Ri); k_r from :func:`bushing_radial_stiffness`
    (``radial_model`` 'report') or :func:`bushing_radial_stiffness_elasticity`
    ('elasticity') unless ``radial`` (N/m, measured/FEA) is given; k_θ = k_r L²/12 with
    L read as the isolator length L_o (the only length eq. 8 defines). Eq. 8
    has no axial term: the isolator is the same bonded annulus as the fig. 11
    bushing, so k_a is eq. 9-b's unless ``axial`` (N/m) is given.
    E, G in Pa; radii and ``length`` (L_o) in m.
    """
    _check_annulus(part, outer_radius, inner_radius, length)
    torsional = G * 2.0 * math.pi * length * outer_radius ** 2 / math.log(
        outer_radius / inner_radius)
    if radial is None:
        radial = _bushing_radial(E, G, outer_radius, inner_radius, length, radial_model, part,
                                 '8')
    if axial is None:
        axial = cylindrical_bushing_axial_stiffness(G, outer_radius, inner_radius, length)
    return AxisymmetricStiffness(torsional, radial, radial * length ** 2 / 12.0, axial)


def flex_disk_stiffness(E: float, outer_radius: float, inner_radius: float, thickness: float,
                        part: str = 'flex disk') -> AxisymmetricStiffness:
    """
    Flex-disk / giubo coupling (fig. 10), eqs. 7-a and 7-b.

    The elastomeric disk between the two 3-pin flanges is six linear springs:
    k_t = 27/(4π) E (Ro² − Ri²) L, k_r = 18/π E L (Ro − Ri)/(Ro + Ri),
    k_θ = πE (Ro⁴ − Ri⁴)/(8L), k_a = πE (Ro² − Ri²)/L, with L the disk
    thickness (m), radii in m, E in Pa; valid for 0 <= Ri < Ro.
    """
    _check_annulus(part, outer_radius, inner_radius, thickness, allow_solid=True)
    annulus = outer_radius ** 2 - inner_radius ** 2
    return AxisymmetricStiffness(
        torsional=27.0 / (4.0 * math.pi) * E * annulus * thickness,
        radial=E * 18.0 / math.pi * (outer_radius - inner_radius)
        / (outer_radius + inner_radius) * thickness,
        angular=E * math.pi / (8.0 * thickness) * (outer_radius ** 4 - inner_radius ** 4),
        axial=E * math.pi * annulus / thickness)


def cylindrical_bushing_stiffness(E: float, G: float, outer_radius: float, inner_radius: float,
                                  length: float, radial: Optional[float] = None,
                                  part: str = 'cylindrical bushing',
                                  radial_model: str = 'report') -> 'AxisymmetricStiffness':
    """
    Cylindrical bushing elastomeric engine mount (fig. 11), eqs. 9-a and 9-b.

    k_t = 4πG·L·Ro²Ri²/(Ro² − Ri²); k_r by ``radial_model`` as for
    :func:`torsional_isolator_stiffness` unless ``radial`` (N/m) is given; k_θ = k_r L²/12;
    k_a from :func:`cylindrical_bushing_axial_stiffness`. E, G in Pa, m.
    """
    _check_annulus(part, outer_radius, inner_radius, length)
    torsional = G * 4.0 * math.pi * length * outer_radius ** 2 * inner_radius ** 2 / (
        outer_radius ** 2 - inner_radius ** 2)
    if radial is None:
        radial = _bushing_radial(E, G, outer_radius, inner_radius, length, radial_model, part,
                                 '9-a')
    axial = cylindrical_bushing_axial_stiffness(G, outer_radius, inner_radius, length)
    return AxisymmetricStiffness(torsional, radial, radial * length ** 2 / 12.0, axial)


def sandwich_stud_stiffness(E: float, G: float, area: float, second_moment: float,
                            polar_moment: float, length: float,
                            shear_form_factor: float = SOLID_CIRCLE_SHEAR_FORM_FACTOR
                            ) -> AxisymmetricStiffness:
    """
    Vibration-dampening sandwich stud mount (fig. 12), eqs. 10-a/b/c.

    The rubber element is a short beam clamped at both plates (bending,
    transverse shear with form factor f_s, torsion, axial):
    k_r = 1/(L³/(12EI) + f_s L/(GA)), k_rθ = 1/(L²/(6EI) + 2f_s/(GA)),
    k_θ = 4EI/L · (3EI f_s + GAL²)/(12EI f_s + GAL²), k_a = EA/L, k_t = GJ/L.
    ``area`` m², ``second_moment`` I and ``polar_moment`` J in m⁴, ``length``
    L in m. :meth:`AxisymmetricStiffness.matrix` gives the eq. 10-a 6x6.
    """
    ei = E * second_moment
    ga = G * area
    f_s = shear_form_factor
    return AxisymmetricStiffness(
        torsional=G * polar_moment / length,
        radial=1.0 / (length ** 3 / (12.0 * ei) + f_s * length / ga),
        angular=4.0 * ei / length * (3.0 * ei * f_s + ga * length ** 2)
        / (12.0 * ei * f_s + ga * length ** 2),
        axial=E * area / length,
        radial_angular=1.0 / (length ** 2 / (6.0 * ei) + 2.0 * f_s / ga))


def gear_mesh_matrix(mesh_stiffness: float, base_radius: float, ratio: float,
                     internal: bool = False) -> np.ndarray:
    """
    Torsional stiffness coupling two shafts through a gear mesh, 2x2 over [φ_a, φ_b].

    The mesh spring ``mesh_stiffness`` (N/m, along the line of action) sees
    δ = r_a φ_a + s r_b φ_b with r_b = ``ratio`` · r_a (``ratio`` = N_b/N_a =
    ω_a/|ω_b|, ``base_radius`` r_a in m) and s = +1 for an external mesh
    (shafts counter-rotate), −1 for an internal one; returns N*m/rad.
    """
    s = -1.0 if internal else 1.0
    k_a = mesh_stiffness * base_radius ** 2
    return k_a * np.array([[1.0, s * ratio], [s * ratio, ratio ** 2]])


def gear_speed_ratio(ratio: float, internal: bool = False) -> float:
    """Speed of the driven shaft b per unit speed of shaft a (negative: counter-rotating)."""
    return (1.0 if internal else -1.0) / ratio


def _axis_rotation(axis, part):
    """Rows are the local (x along the element axis, y, z) unit vectors in rig coordinates."""
    frames = {'x': ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
              'y': ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
              'z': ((0, 0, 1), (1, 0, 0), (0, 1, 0))}
    name = str(axis).strip().lower()
    sign = -1.0 if name.startswith('-') else 1.0
    key = name.lstrip('+-')
    if key not in frames:
        raise RotorModelError(f"{part}: axis must be one of x, y, z, -x, -y, -z; got '{axis}'")
    rows = np.array(frames[key], dtype=float)
    # Flipping the element axis keeps the frame right-handed by flipping local z.
    rows[0] *= sign
    rows[2] *= sign
    return rows


# q_node[k] = q_xyz[_NODE_FROM_XYZ[k]] with q_xyz = [x, y, z, rx, ry, rz].
_NODE_FROM_XYZ = np.array([1, 5, 2, 4, 0, 3])


def rotate_to_rig(k_local: np.ndarray, axis: str, part: str = 'mount') -> np.ndarray:
    """
    Rotate a 6x6 element stiffness from its own axis to the rig frame.

    ``k_local`` is in [v, θz, w, θy, u, φ] about the element axis (local x),
    ``axis`` one of 'x', 'y', 'z' (or '-x'...) naming the rig direction of
    local x, pointing from the element's grounded end to its loaded end.
    Returns the 6x6 in rig directions [y, rz, z, ry, x, rx].
    """
    select = np.zeros((6, 6))
    select[np.arange(6), _NODE_FROM_XYZ] = 1.0
    rotation = _axis_rotation(axis, part)
    transform = np.kron(np.eye(2), rotation)
    k_xyz = select.T @ k_local @ select
    k_rig_xyz = transform.T @ k_xyz @ transform
    return select @ k_rig_xyz @ select.T


@dataclass(frozen=True)
class GeometryKey:
    """One geometry entry a model reads: name, unit, default (None = required), meaning."""

    name: str
    unit: str
    default: object
    meaning: str
    choices: tuple = ()


@dataclass(frozen=True)
class ComponentModel:
    """A geometry-based stiffness model: its config keys and the equation it uses."""

    name: str
    equation: str
    keys: tuple
    needs_material: bool


_RADII = (GeometryKey('outer_radius', 'm', None, 'outer radius Ro of the rubber annulus'),
          GeometryKey('inner_radius', 'm', None, 'inner radius Ri of the rubber annulus'))
_RADIAL_MODEL = GeometryKey('radial_model', 'choice', 'report',
                            'k_r from the report (eqs. 8 / 9-a as printed) or the plane-strain '
                            'elasticity solution of a long bonded bush', RADIAL_MODELS)
_TABLE_KEYS = tuple(
    GeometryKey(d, 'N/m' if d in ('x', 'y', 'z') else 'N*m/rad', None,
                f'{d} stiffness, a value or {{load, deflection}} of the unit-load FEA')
    for d in DIRECTIONS)

COUPLING_MODELS = {
    'torsional_isolator': ComponentModel('torsional_isolator', 'eq. 8', _RADII + (
        GeometryKey('length', 'm', None, 'isolator length L_o'),
        GeometryKey('radial_stiffness', 'N/m', 0.0, 'replaces the eq. 8 k_r when > 0'),
        GeometryKey('axial_stiffness', 'N/m', 0.0, 'replaces the eq. 9-b k_a when > 0'),
        _RADIAL_MODEL), True),
    'flex_disk': ComponentModel('flex_disk', 'eqs. 7-a/7-b', _RADII + (
        GeometryKey('thickness', 'm', None, 'disk thickness L'),), True),
    'flange': ComponentModel('flange', 'fig. 6 unit-load FEA table', _TABLE_KEYS, False),
    'ujoint': ComponentModel('ujoint', 'U-joint: stiff, free in bending', (
        GeometryKey('torsional', 'N*m/rad', RIGID_ROTATIONAL, 'torsional stiffness'),
        GeometryKey('radial', 'N/m', RIGID_TRANSLATIONAL, 'radial stiffness'),
        GeometryKey('axial', 'N/m', RIGID_TRANSLATIONAL, 'axial stiffness')), False),
    'gear_pair': ComponentModel('gear_pair', 'gear mesh, torsion only', (
        GeometryKey('ratio', '', None, 'N_b/N_a = speed of a / speed of b'),
        GeometryKey('mesh_stiffness', 'N/m', None, 'mesh stiffness along the line of action'),
        GeometryKey('base_radius', 'm', None, 'base radius of the gear on shaft a'),
        GeometryKey('internal', 'bool', False, 'internal mesh (same rotation sense)')), False),
}

_MOUNT_AXIS = GeometryKey('axis', 'axis', 'z', 'rig direction of the mount axis, ground -> body')
MOUNT_MODELS = {
    'cylindrical_bushing': ComponentModel('cylindrical_bushing', 'eqs. 9-a/9-b', _RADII + (
        GeometryKey('length', 'm', None, 'bushing length L'),
        GeometryKey('radial_stiffness', 'N/m', 0.0, 'replaces the eq. 9-a k_r when > 0'),
        _RADIAL_MODEL, _MOUNT_AXIS), True),
    'sandwich_stud': ComponentModel('sandwich_stud', 'eqs. 10-a/b/c', (
        GeometryKey('diameter', 'm', None, 'rubber element diameter'),
        GeometryKey('inner_diameter', 'm', 0.0, 'bore of a hollow rubber element'),
        GeometryKey('length', 'm', None, 'rubber height L between the plates'),
        GeometryKey('shear_form_factor', '', SOLID_CIRCLE_SHEAR_FORM_FACTOR,
                    'f_s of eq. 10-b (10/9 for a solid circle)'),
        _MOUNT_AXIS), True),
    'table': ComponentModel('table', 'fig. 6 unit-load FEA table', _TABLE_KEYS + (
        GeometryKey('axis', 'axis', 'x', 'rig direction of the table x axis'),), False),
}


def _get(cfg, name, default=None):
    if isinstance(cfg, dict):
        return cfg.get(name, default)
    return getattr(cfg, name, default)


def _parse_table_entry(value, unit, path):
    if isinstance(value, dict):
        extra = set(value) - {'load', 'deflection'}
        if extra or len(value) != 2:
            raise RotorModelError(
                f'{path}: a unit-load entry needs exactly load and deflection, '
                f'got {sorted(value)}')
        load_unit, deflection_unit = ('N', 'm') if unit == 'N/m' else ('N*m', 'rad')
        load = parse_quantity(value['load'], load_unit, path + '.load')
        deflection = parse_quantity(value['deflection'], deflection_unit, path + '.deflection')
        if deflection == 0.0:
            raise RotorModelError(f'{path}.deflection: must be non-zero')
        stiffness = load / deflection
    else:
        stiffness = parse_quantity(value, unit, path)
    if stiffness < 0.0:
        raise RotorModelError(f'{path}: stiffness must be >= 0, got {stiffness:g} {unit}')
    return stiffness


def parse_geometry(model: ComponentModel, geometry: Optional[Mapping[str, Any]],
                   path: str) -> dict[str, Any]:
    """
    Parse a part's raw ``geometry`` mapping against ``model.keys``.

    Values may be SI numbers or unit strings; returns name -> float (str for
    ``axis``, bool for ``internal``). Unknown or missing keys raise
    :class:`RotorModelError` naming ``path``.geometry.<key>.
    """
    geometry = dict(geometry or {})
    known = {key.name: key for key in model.keys}
    unknown = sorted(set(geometry) - set(known))
    if unknown:
        raise RotorModelError(
            f'{path}.geometry: unknown key(s) {unknown} for model {model.name} '
            f'({model.equation}); allowed: {sorted(known)}')
    values = {}
    for key in model.keys:
        key_path = f'{path}.geometry.{key.name}'
        if key.name not in geometry:
            if key.default is None:
                raise RotorModelError(
                    f'{key_path}: required by model {model.name} ({model.equation}): '
                    f'{key.meaning} [{key.unit or "dimensionless"}]')
            values[key.name] = key.default
            continue
        raw = geometry[key.name]
        if key.choices:
            if raw not in key.choices:
                raise RotorModelError(f'{key_path}: {raw!r} is not one of {list(key.choices)} '
                                      f'({key.meaning})')
            values[key.name] = raw
        elif key.unit == 'axis':
            values[key.name] = str(raw)
        elif key.unit == 'bool':
            if not isinstance(raw, bool):
                raise RotorModelError(f'{key_path}: must be true or false, got {raw!r}')
            values[key.name] = raw
        elif key in _TABLE_KEYS:
            values[key.name] = _parse_table_entry(raw, key.unit, key_path)
        else:
            values[key.name] = parse_quantity(raw, key.unit, key_path)
            if values[key.name] < 0.0:
                raise RotorModelError(f'{key_path}: must be >= 0, got {raw!r}')
    return values


def _material(cfg, materials, model, path):
    name = _get(cfg, 'material')
    if not model.needs_material:
        return None
    if name is None:
        raise RotorModelError(f'{path}.material: model {model.name} needs a material (E, G)')
    if name not in materials:
        raise RotorModelError(
            f"{path}.material: unknown material '{name}'; defined: {sorted(materials)}")
    return materials[name]


def _lookup(registry, cfg, path, kind):
    name = _get(cfg, 'model')
    if name not in registry:
        raise RotorModelError(
            f"{path}.model: '{name}' is not a geometry {kind} model; allowed: {sorted(registry)}")
    return registry[name]


def _part_path(cfg, path, kind):
    if path is not None:
        return path
    name = _get(cfg, 'name')
    return f'{kind} {name}' if name else kind


def _axisymmetric(model, g, material, path):
    """Return the local-axis element of an eq. 7-10 model."""
    if model.name == 'torsional_isolator':
        return torsional_isolator_stiffness(
            material.E, material.G, g['outer_radius'], g['inner_radius'], g['length'],
            radial=g['radial_stiffness'] or None, axial=g['axial_stiffness'] or None, part=path,
            radial_model=g['radial_model'])
    if model.name == 'flex_disk':
        return flex_disk_stiffness(material.E, g['outer_radius'], g['inner_radius'],
                                   g['thickness'], part=path)
    if model.name == 'cylindrical_bushing':
        return cylindrical_bushing_stiffness(
            material.E, material.G, g['outer_radius'], g['inner_radius'], g['length'],
            radial=g['radial_stiffness'] or None, part=path, radial_model=g['radial_model'])
    if model.name == 'sandwich_stud':
        outer, inner = g['diameter'], g['inner_diameter']
        if not 0.0 <= inner < outer or g['length'] <= 0.0:
            raise RotorModelError(
                f'{path}.geometry: sandwich stud needs 0 <= inner_diameter < diameter and '
                f'length > 0, got {inner:g} m, {outer:g} m, {g["length"]:g} m')
        second_moment = math.pi * (outer ** 4 - inner ** 4) / 64.0
        return sandwich_stud_stiffness(
            material.E, material.G, math.pi * (outer ** 2 - inner ** 2) / 4.0, second_moment,
            2.0 * second_moment, g['length'], g['shear_form_factor'])
    if model.name == 'ujoint':
        return AxisymmetricStiffness(g['torsional'], g['radial'], 0.0, g['axial'])
    raise AssertionError(model.name)


def _six_by_six(model, g, material, path):
    if model.name in ('flange', 'table'):
        return np.diag([g[d] for d in DIRECTIONS])
    return _axisymmetric(model, g, material, path).matrix()


def coupling_matrix(coupling_cfg: 'Part', materials: Mapping[str, 'Material'],
                    path: Optional[str] = None) -> np.ndarray:
    """
    Stiffness (12, 12) of a geometry-model coupling over [node_a 6 DOF, node_b 6 DOF].

    Node DOF order [v, θz, w, θy, u, φ]; SI (N/m, N*m/rad). For the
    zero-length couplings it is [[k, −k], [−k, k]] with k the 6x6 of the
    model; for ``gear_pair`` only the two torsion DOFs are joined, through
    :func:`gear_mesh_matrix`. ``materials`` maps name -> object with E, G (Pa).
    ``path`` (e.g. 'couplings[3]') prefixes error messages.
    """
    path = _part_path(coupling_cfg, path, 'coupling')
    model = _lookup(COUPLING_MODELS, coupling_cfg, path, 'coupling')
    g = parse_geometry(model, _get(coupling_cfg, 'geometry'), path)
    full = np.zeros((12, 12))
    if model.name == 'gear_pair':
        if g['ratio'] <= 0.0:
            raise RotorModelError(f'{path}.geometry.ratio: must be > 0, got {g["ratio"]:g}')
        full[np.ix_([5, 11], [5, 11])] = gear_mesh_matrix(
            g['mesh_stiffness'], g['base_radius'], g['ratio'], g['internal'])
        return full
    k = _six_by_six(model, g, _material(coupling_cfg, materials, model, path), path)
    return np.block([[k, -k], [-k, k]])


def mount_matrix(mount_cfg: 'Part', materials: Mapping[str, 'Material'],
                 path: Optional[str] = None) -> np.ndarray:
    """
    Stiffness (6, 6) of a geometry-model mount at its body point, other end grounded.

    Rig directions [y, rz, z, ry, x, rx]; SI. The model's own axis (bushing or
    stud axis, ground -> body) is ``geometry.axis`` (default 'z', vertical).
    """
    path = _part_path(mount_cfg, path, 'mount')
    model = _lookup(MOUNT_MODELS, mount_cfg, path, 'mount')
    g = parse_geometry(model, _get(mount_cfg, 'geometry'), path)
    k = _six_by_six(model, g, _material(mount_cfg, materials, model, path), path)
    return rotate_to_rig(k, g['axis'], path)


def derived_stiffness(part_cfg: 'Part', materials: Mapping[str, 'Material'],
                      path: Optional[str] = None) -> dict[str, float]:
    """
    Stiffness terms a geometry model derived, name -> SI float, for ``rotor-model validate``.

    Couplings and mounts give torsional, radial, angular, axial (and
    radial_angular for the sandwich stud) about their own axis; flange/table
    models their six direction terms; gear pairs mesh, torsional (referred to
    shaft a), ratio and speed_ratio. Units in :data:`STIFFNESS_UNITS`.
    """
    name = _get(part_cfg, 'model')
    registry = COUPLING_MODELS if name in COUPLING_MODELS else MOUNT_MODELS
    kind = 'coupling' if registry is COUPLING_MODELS else 'mount'
    path = _part_path(part_cfg, path, kind)
    model = _lookup(registry, part_cfg, path, kind)
    g = parse_geometry(model, _get(part_cfg, 'geometry'), path)
    if model.name in ('flange', 'table'):
        return {d: g[d] for d in DIRECTIONS}
    if model.name == 'gear_pair':
        return {'mesh': g['mesh_stiffness'],
                'torsional': g['mesh_stiffness'] * g['base_radius'] ** 2,
                'ratio': g['ratio'], 'speed_ratio': gear_speed_ratio(g['ratio'], g['internal'])}
    material = _material(part_cfg, materials, model, path)
    return _axisymmetric(model, g, material, path).as_dict()


def part_stiffness_rows(config: 'RigConfig') -> list[list[str]]:
    """
    Rows [part, model, equation, derived stiffness] of every geometry-model part of a RigConfig.

    For ``rotor-model validate``: the derived terms joined as
    ``'torsional 12.9 N*m/rad, radial 2.24e+06 N/m, ...'`` (units from
    :data:`STIFFNESS_UNITS`); explicit couplings and mounts are skipped.
    """
    parts = _geometry_parts(config)
    rows = []
    for label, part, registry in parts:
        model = _lookup(registry, part, label, 'part')
        terms = derived_stiffness(part, config.materials, label)
        text = ', '.join(f'{term} {value:.4g} {STIFFNESS_UNITS.get(term, "")}'.rstrip()
                         for term, value in terms.items())
        rows.append([label, model.name, model.equation, text])
    return rows


def _geometry_parts(config):
    """(label, part, registry) of every geometry-model coupling and mount of a RigConfig."""
    parts = [(f'couplings[{i}] {c.name}', c, COUPLING_MODELS)
             for i, c in enumerate(config.couplings) if c.model != 'explicit']
    parts += [(f'bodies[{i}] {b.name} mounts[{j}]' + (f' {m.name}' if m.name else ''), m,
               MOUNT_MODELS)
              for i, b in enumerate(config.bodies) for j, m in enumerate(b.mounts)
              if m.model != 'explicit']
    return parts


def bushing_radial_warnings(config: 'RigConfig',
                            ratio: float = RADIAL_MODEL_WARN_RATIO) -> list[str]:
    """
    One-line warnings for bonded bushings whose two radial models differ by more than ``ratio``.

    Every ``cylindrical_bushing`` mount and ``torsional_isolator`` coupling of a
    RigConfig whose k_r comes from a formula (no ``geometry.radial_stiffness``)
    is compared: eqs. 8 / 9-a as printed against
    :func:`bushing_radial_stiffness_elasticity`. A printed formula that is
    undefined (Ro/Ri <= :data:`BUSHING_RADIAL_MIN_RATIO`) is warned about too.
    """
    found = []
    for label, part, registry in _geometry_parts(config):
        if part.model not in ('cylindrical_bushing', 'torsional_isolator'):
            continue
        model = registry[part.model]
        g = parse_geometry(model, part.geometry, label)
        if g['radial_stiffness'] > 0.0:
            continue
        material = _material(part, config.materials, model, label)
        outer, inner, length = g['outer_radius'], g['inner_radius'], g['length']
        _check_annulus(label, outer, inner, length)
        beta = outer / inner
        elastic = bushing_radial_stiffness_elasticity(material.G, outer, inner, length)
        equation = model.equation.split('/')[0].replace('eqs.', 'eq.').strip()
        if _bushing_radial_denominator(beta) <= 0.0 or beta <= BUSHING_RADIAL_MIN_RATIO:
            found.append(f"{label}: the report's k_r ({equation}) is undefined at Ro/Ri = "
                         f'{beta:.3g} (needs > {BUSHING_RADIAL_MIN_RATIO:.2f}); the elasticity '
                         f'solution gives {elastic:.3g} N/m')
            continue
        printed = bushing_radial_stiffness(material.E, outer, inner, length, label)
        factor = max(printed / elastic, elastic / printed)
        if factor > ratio:
            used = 'elasticity' if g['radial_model'] == 'elasticity' else 'report'
            found.append(
                f'{label}: radial stiffness {printed:.3g} N/m ({equation} as printed) is '
                f'{printed / elastic:.2g}x the plane-strain elasticity solution {elastic:.3g} '
                f'N/m of a long bonded bush (Ro/Ri = {beta:.3g}); the model uses '
                f'radial_model: {used}. For a real mount set geometry.radial_model: elasticity '
                f'or give geometry.radial_stiffness (measured or FEA)')
    return found


def check_gear_speed_ratios(config: 'RigConfig', tolerance: float = 1e-6) -> None:
    """
    Check every ``gear_pair`` against its shafts' ``speed_ratio`` in a RigConfig.

    The driven shaft (second station) must turn at :func:`gear_speed_ratio`
    times the first; raises :class:`RotorModelError` naming the coupling,
    the shafts' ratios and the ratio the mesh implies.
    """
    for i, coupling in enumerate(config.couplings):
        if coupling.model != 'gear_pair':
            continue
        path = f'couplings[{i}] {coupling.name}'
        g = parse_geometry(COUPLING_MODELS['gear_pair'], coupling.geometry, path)
        a, b = (config.shaft(s.split('@', 1)[0].strip()) for s in coupling.between)
        implied = a.speed_ratio * gear_speed_ratio(g['ratio'], g['internal'])
        if abs(b.speed_ratio - implied) > tolerance * max(1.0, abs(implied)):
            raise RotorModelError(
                f'{path}: the mesh (ratio {g["ratio"]:g}, '
                f'{"internal" if g["internal"] else "external"}) makes shaft {b.name!r} turn at '
                f'{implied:g} x the reference speed, but its speed_ratio is {b.speed_ratio:g}; '
                f'set shafts {b.name}.speed_ratio: {implied:g}')
