"""
Element matrices, one class per element type (report eq. 1-2).

Node DOF order is the report's eq. 1: [v, θz, w, θy, u, φ] =
[y, rz, z, ry, x, rx], with θz = dv/dx and θy = -dw/dx. A shaft element
has 12 DOF (two nodes). Gyroscopic and circulatory matrices are per rad/s of
the element's own spin speed.
"""
from dataclasses import dataclass
import functools
from typing import TYPE_CHECKING, Union

import numpy as np

if TYPE_CHECKING:    # the element code reads config terms but needs no pydantic to run
    from rotor_model.config import (
        BearingDamping,
        BearingStiffness,
        BodyInertia,
        CouplingDamping,
        CouplingStiffness,
        MountDamping,
        MountStiffness,
    )

# Indices in a node's 6 DOF.
Y, RZ, Z, RY, X, RX = range(6)

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(6)
_XI = 0.5 * (_GAUSS_X + 1.0)
_WEIGHT = 0.5 * _GAUSS_W


def cowper_shear_coefficient(poisson: float, inner_diameter: float,
                             outer_diameter: float) -> float:
    """Return Cowper's shear coefficient κ of a hollow circular section (dimensionless)."""
    m = inner_diameter / outer_diameter
    m2 = (1.0 + m * m) ** 2
    denominator = (7.0 + 6.0 * poisson) * m2 + (20.0 + 12.0 * poisson) * m * m
    return 6.0 * (1.0 + poisson) * m2 / denominator


@functools.lru_cache(maxsize=4096)
def _plane_shape_functions(length, phi):
    """
    Timoshenko (φ>0) or Euler-Bernoulli (φ=0) shape functions at Gauss points.

    Returns N_v, N_ψ, dN_v/dx, dN_ψ/dx, each (n_gauss, 4) over the plane DOF
    [v1, ψ1, v2, ψ2]; ψ is the section rotation (= slope for EB).
    """
    xi = _XI
    a = 1.0 / (1.0 + phi)
    L = length
    nv = a * np.stack([1 - 3 * xi**2 + 2 * xi**3 + phi * (1 - xi),
                       L * (xi - 2 * xi**2 + xi**3 + 0.5 * phi * (xi - xi**2)),
                       3 * xi**2 - 2 * xi**3 + phi * xi,
                       L * (-xi**2 + xi**3 - 0.5 * phi * (xi - xi**2))], axis=1)
    npsi = a * np.stack([6.0 / L * (xi**2 - xi),
                         1 - 4 * xi + 3 * xi**2 + phi * (1 - xi),
                         6.0 / L * (xi - xi**2),
                         -2 * xi + 3 * xi**2 + phi * xi], axis=1)
    dnv = a / L * np.stack([-6 * xi + 6 * xi**2 - phi + 0 * xi,
                            L * (1 - 4 * xi + 3 * xi**2 + 0.5 * phi * (1 - 2 * xi)),
                            6 * xi - 6 * xi**2 + phi,
                            L * (-2 * xi + 3 * xi**2 - 0.5 * phi * (1 - 2 * xi))], axis=1)
    dnpsi = a / L * np.stack([6.0 / L * (2 * xi - 1),
                              -4 + 6 * xi - phi + 0 * xi,
                              6.0 / L * (1 - 2 * xi),
                              -2 + 6 * xi + phi], axis=1)
    return nv, npsi, dnv, dnpsi


def _selectors():
    """Signed selectors from the 12 element DOF to each plane's [v1, ψ1, v2, ψ2]."""
    s_xy = np.zeros((4, 12))
    s_xz = np.zeros((4, 12))
    for k, node in enumerate((0, 6)):
        s_xy[2 * k, node + Y] = 1.0
        s_xy[2 * k + 1, node + RZ] = 1.0
        s_xz[2 * k, node + Z] = 1.0
        s_xz[2 * k + 1, node + RY] = -1.0   # ψ_xz = dw/dx = -θy
    return s_xy, s_xz


_S_XY, _S_XZ = _selectors()
_AXIAL = np.array([X, 6 + X])
_TORSION = np.array([RX, 6 + RX])


@dataclass(frozen=True)
class Tube:
    """Section properties of one concentric tube (SI)."""

    E: float
    G: float
    density: float
    internal_damping: float
    outer_diameter: float
    inner_diameter: float

    @property
    def area(self) -> float:
        """Cross-section in m^2."""
        return np.pi / 4.0 * (self.outer_diameter**2 - self.inner_diameter**2)

    @property
    def second_moment(self) -> float:
        """Diametral second moment of area I (m^4)."""
        return np.pi / 64.0 * (self.outer_diameter**4 - self.inner_diameter**4)

    @property
    def shear_coefficient(self) -> float:
        """Cowper's κ for this tube."""
        return cowper_shear_coefficient(self.E / (2.0 * self.G) - 1.0, self.inner_diameter,
                                        self.outer_diameter)


@dataclass(frozen=True)
class ShaftElement:
    """
    Two-node, 12-DOF rotating beam-rod-torsion element (eq. 2).

    Euler-Bernoulli or Timoshenko bending in two planes with rotary inertia,
    axial rod, torsion, gyroscopics, and rotating-frame damping giving a
    damping matrix and the circulatory stiffness K_rd of eq. 3.
    """

    length: float
    tube: Tube
    timoshenko: bool = False

    @functools.cached_property
    def _plane(self):
        t = self.tube
        ei = t.E * t.second_moment
        kga = t.shear_coefficient * t.G * t.area
        phi = 12.0 * ei / (kga * self.length**2) if self.timoshenko else 0.0
        nv, npsi, dnv, dnpsi = _plane_shape_functions(self.length, phi)
        w = _WEIGHT * self.length
        mass = (t.density * t.area * np.einsum('g,gi,gj->ij', w, nv, nv))
        rotary = t.density * t.second_moment * np.einsum('g,gi,gj->ij', w, npsi, npsi)
        stiff = ei * np.einsum('g,gi,gj->ij', w, dnpsi, dnpsi)
        if self.timoshenko:
            gamma = dnv - npsi
            stiff = stiff + kga * np.einsum('g,gi,gj->ij', w, gamma, gamma)
        return mass, rotary, stiff

    def _rod(self, coefficient):
        return coefficient / self.length * np.array([[1.0, -1.0], [-1.0, 1.0]])

    @functools.cached_property
    def mass(self) -> np.ndarray:
        """Consistent mass matrix (12, 12), kg and kg*m^2."""
        t = self.tube
        mass4, rotary4, _ = self._plane
        m = _S_XY.T @ (mass4 + rotary4) @ _S_XY + _S_XZ.T @ (mass4 + rotary4) @ _S_XZ
        ma = t.density * t.area * self.length / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
        mt = 2.0 * t.density * t.second_moment * self.length / 6.0 * np.array(
            [[2.0, 1.0], [1.0, 2.0]])
        m[np.ix_(_AXIAL, _AXIAL)] += ma
        m[np.ix_(_TORSION, _TORSION)] += mt
        return m

    @functools.cached_property
    def stiffness(self) -> np.ndarray:
        """Elastic stiffness matrix (12, 12): bending (+shear), axial, torsion."""
        t = self.tube
        k = self.bending_stiffness.copy()
        k[np.ix_(_AXIAL, _AXIAL)] += self._rod(t.E * t.area)
        k[np.ix_(_TORSION, _TORSION)] += self._rod(t.G * 2.0 * t.second_moment)
        return k

    @functools.cached_property
    def bending_stiffness(self) -> np.ndarray:
        """Bending (+shear) part of the stiffness (12, 12)."""
        _, _, stiff4 = self._plane
        return _S_XY.T @ stiff4 @ _S_XY + _S_XZ.T @ stiff4 @ _S_XZ

    @functools.cached_property
    def gyroscopic(self) -> np.ndarray:
        """Gyroscopic matrix per rad/s of spin (12, 12), skew-symmetric."""
        _, rotary4, _ = self._plane
        # Polar inertia per length is twice the diametral one for a tube.
        return 2.0 * (_S_XY.T @ rotary4 @ _S_XZ - _S_XZ.T @ rotary4 @ _S_XY)

    @functools.cached_property
    def internal_damping(self) -> np.ndarray:
        """Rotating-frame viscous damping ξ_s K (12, 12), N*s/m (eq. 2)."""
        return self.tube.internal_damping * self.stiffness

    @functools.cached_property
    def circulatory(self) -> np.ndarray:
        """K_rd per rad/s of spin (12, 12): ξ_s couples the bending planes (eq. 3)."""
        _, _, stiff4 = self._plane
        return self.tube.internal_damping * (_S_XY.T @ stiff4 @ _S_XZ - _S_XZ.T @ stiff4 @ _S_XY)


@dataclass(frozen=True)
class DiskElement:
    """Rigid disk at a node: mass, diametral and polar inertia, gyroscopics."""

    mass_: float
    polar_inertia: float
    diametral_inertia: float

    @property
    def mass(self) -> np.ndarray:
        """Mass matrix (6, 6)."""
        return np.diag([self.mass_, self.diametral_inertia, self.mass_, self.diametral_inertia,
                        self.mass_, self.polar_inertia])

    @property
    def gyroscopic(self) -> np.ndarray:
        """Gyroscopic matrix per rad/s of spin (6, 6): I_d θ̈y + I_p Ω θ̇z = M_y."""
        g = np.zeros((6, 6))
        g[RY, RZ] = self.polar_inertia
        g[RZ, RY] = -self.polar_inertia
        return g


def bearing_matrix(k: Union['BearingStiffness', 'BearingDamping']) -> np.ndarray:
    """Node 6x6 matrix from bearing terms {yy, zz, yz, zy, xx, tilt, torsion}."""
    m = np.zeros((6, 6))
    m[Y, Y], m[Z, Z], m[Y, Z], m[Z, Y] = k.yy, k.zz, k.yz, k.zy
    m[X, X] = k.xx
    m[RY, RY] = m[RZ, RZ] = k.tilt
    m[RX, RX] = k.torsion
    return m


def coupling_diagonal(terms: Union['CouplingStiffness', 'CouplingDamping']) -> np.ndarray:
    """Node 6x6 diagonal from coupling terms {torsional, radial, angular, axial}."""
    return np.diag([terms.radial, terms.angular, terms.radial, terms.angular, terms.axial,
                    terms.torsional])


def mount_diagonal(terms: Union['MountStiffness', 'MountDamping']) -> np.ndarray:
    """Point 6x6 diagonal from mount terms {x, y, z, rx, ry, rz}."""
    return np.diag([terms.y, terms.rz, terms.z, terms.ry, terms.x, terms.rx])


def two_node(k: np.ndarray) -> np.ndarray:
    """12x12 matrix of a spring ``k`` (6, 6) acting on the relative motion of two nodes."""
    return np.block([[k, -k], [-k, k]])


def rigid_point_map(offset: np.ndarray) -> np.ndarray:
    """
    Map (6, 6) from a body's CG DOF to a point's DOF, both [y, rz, z, ry, x, rx].

    ``offset`` = point − CG (m, rig frame). Small rotations: u_P = u + θ × r.
    """
    rx_, ry_, rz_ = offset
    t = np.eye(6)
    # x_P = x + θy r_z − θz r_y
    t[X, RY] += rz_
    t[X, RZ] -= ry_
    # y_P = y + θz r_x − θx r_z
    t[Y, RZ] += rx_
    t[Y, RX] -= rz_
    # z_P = z + θx r_y − θy r_x
    t[Z, RX] += ry_
    t[Z, RY] -= rx_
    return t


def body_mass(mass: float, inertia: 'BodyInertia') -> np.ndarray:
    """Mass matrix (6, 6) of a rigid body at its CG; ``inertia`` has xx..yz tensor entries."""
    m = np.zeros((6, 6))
    m[Y, Y] = m[Z, Z] = m[X, X] = mass
    rot = [RX, RY, RZ]
    tensor = np.array([[inertia.xx, inertia.xy, inertia.xz],
                       [inertia.xy, inertia.yy, inertia.yz],
                       [inertia.xz, inertia.yz, inertia.zz]])
    m[np.ix_(rot, rot)] = tensor
    return m
