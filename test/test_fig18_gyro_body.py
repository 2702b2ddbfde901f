"""
Report fig. 18: a spinning rotor carried by a rigid body on springs, against its closed form.

A short, stiff rotor (shaft + flywheel disk, polar inertia I_p) runs in two
bearings fixed to a rigid body whose CG is at the disk; the body sits on two
mounts at x = ±a, so its tilt about y and z has stiffness k_ry = 2 k_z a²,
k_rz = 2 k_y a² and, by symmetry, no coupling to translation. With the rotor
following the body, the tilt of the whole (inertia I_y, I_z: body + disk
diametral + shaft) obeys

    I_y θ̈_y + k_ry θ_y − I_p Ω θ̇_z = 0,   I_z θ̈_z + k_rz θ_z + I_p Ω θ̇_y = 0,

so (k_ry − I_y ω²)(k_rz − I_z ω²) = (I_p Ω ω)². For I_y = I_z = I_t and
k_ry = k_rz = k_t it factors into ω² ∓ (I_p Ω / I_t) ω − k_t / I_t = 0: the
forward root ω_f = a + √(a² + ω_0²) and the backward ω_b = −a + √(a² + ω_0²),
a = I_p Ω / (2 I_t). The FE model's rotor is flexible and its bearings are
springs, so the model converges to the closed form as the bearings stiffen.
"""
import math

import numpy as np
import pytest
from rotor_model import studies
from rotor_model.modal import modes

RHO, D, L = 7850.0, 0.1, 0.2           # shaft: steel, diameter and length (m)
ARM = 0.3                              # mount offset a from the CG (m)
DISK_IP, DISK_ID = 0.2, 0.1            # flywheel polar / diametral inertia (kg m^2)


def carried_rotor(bearing_k=1e10, body_iyy=0.5, body_izz=0.5, ky=1e5, kz=1e5):
    """Rotor in two bearings on a rigid body on two mounts (the fig. 18 mechanism)."""
    return {
        'rig': 'rotor carried by a body on springs',
        'materials': {'steel': {'E': 2.05e11, 'G': 7.9e10, 'density': RHO}},
        'shafts': [{'name': 'r', 'material': 'steel', 'start': 1.0 - L / 2,
                    'sections': [{'length': L, 'outer_diameter': D, 'elements': 4}]}],
        'disks': [{'name': 'flywheel', 'at': 'r@100 mm', 'mass': 8.0,
                   'polar_inertia': DISK_IP, 'diametral_inertia': DISK_ID}],
        'bearings': [{'name': 'front', 'at': 'r@start', 'to': 'body',
                      'k': {'yy': bearing_k, 'zz': bearing_k, 'xx': bearing_k}},
                     {'name': 'rear', 'at': 'r@end', 'to': 'body',
                      'k': {'yy': bearing_k, 'zz': bearing_k}}],
        'bodies': [{'name': 'body', 'mass': 20.0, 'center_of_gravity': [1.0, 0.0, 0.0],
                    'inertia': {'xx': 0.3, 'yy': body_iyy, 'zz': body_izz},
                    'mounts': [{'name': f'k{i}', 'at': [1.0 + side * ARM, 0.0, 0.0],
                                'stiffness': {'x': 1e6, 'y': ky, 'z': kz, 'rx': 1e4}}
                               for i, side in enumerate((-1, 1))]}],
    }


def shaft_inertia():
    """Return (transverse about its centre, polar) inertia of the solid shaft, kg m^2."""
    mass = RHO * math.pi * D ** 2 / 4 * L
    return mass * (L ** 2 / 12 + D ** 2 / 16), mass * D ** 2 / 8


def tilt_roots_hz(speed, body_iyy, body_izz, ky, kz):
    """Both roots (Hz) of (k_ry − I_y ω²)(k_rz − I_z ω²) = (I_p Ω ω)², ascending."""
    transverse, polar = shaft_inertia()
    iy, iz = body_iyy + DISK_ID + transverse, body_izz + DISK_ID + transverse
    k_ry, k_rz = 2 * kz * ARM ** 2, 2 * ky * ARM ** 2
    h = (DISK_IP + polar) * speed
    w2 = np.roots([iy * iz, -(k_ry * iz + k_rz * iy + h ** 2), k_ry * k_rz])
    return np.sort(np.sqrt(w2.real)) / (2 * math.pi)


def model_tilt_modes(model, speed):
    """Return the two body-tilt modes: the lowest with no body translation (symmetry)."""
    base = model.dofs.index('body:y')
    found = []
    for mode in modes(model, speed, 12):
        q = np.abs(mode.shape[base:base + 6])   # [y, rz, z, ry, x, rx]
        tilt = ARM * max(q[1], q[3])
        if not mode.is_rigid and tilt > 0 and max(q[0], q[2], q[4]) < 1e-3 * tilt:
            found.append(mode)
    return sorted(found, key=lambda m: m.frequency_hz)[:2]


def orbit_sense(model, mode):
    """+1 forward, −1 backward: orbit sense of the rotor's lateral DOF about +x."""
    nodes = np.arange(model.n_shaft_nodes)
    v, w = mode.shape[6 * nodes], mode.shape[6 * nodes + 2]
    return float(np.sign(np.sum(np.imag(v * np.conj(w)))))


@pytest.mark.parametrize('rpm', [0.0, 3000.0, 6000.0])
def test_isotropic_body_tilt_splits_by_ip_omega(rpm):
    """Equal inertias and springs: ω = ±I_pΩ/2I_t + √((I_pΩ/2I_t)² + k_t/I_t), forward on top."""
    speed = rpm * 2 * math.pi / 60
    model = studies.build(carried_rotor())
    found = model_tilt_modes(model, speed)
    assert len(found) == 2
    transverse, polar = shaft_inertia()
    i_t = 0.5 + DISK_ID + transverse
    a = (DISK_IP + polar) * speed / (2 * i_t)
    w0 = math.sqrt(2 * 1e5 * ARM ** 2 / i_t)
    exact = np.array([-a + math.hypot(a, w0), a + math.hypot(a, w0)]) / (2 * math.pi)
    np.testing.assert_allclose([m.frequency_hz for m in found], exact, rtol=1e-3)
    if rpm > 0:
        assert [orbit_sense(model, m) for m in found] == [-1.0, 1.0]   # backward, forward


def test_anisotropic_body_tilt_follows_the_coupled_closed_form():
    """Different pitch/yaw inertia and springs: both roots of the coupled quartic."""
    shape = {'body_iyy': 0.4, 'body_izz': 0.7, 'ky': 1.6e5, 'kz': 0.8e5}
    model = studies.build(carried_rotor(**shape))
    for rpm in (0.0, 2000.0, 5000.0, 8000.0):
        speed = rpm * 2 * math.pi / 60
        found = model_tilt_modes(model, speed)
        np.testing.assert_allclose([m.frequency_hz for m in found],
                                   tilt_roots_hz(speed, **shape), rtol=1e-3)


def test_converges_as_the_bearings_stiffen():
    """The error against the rigid-rotor closed form falls as the bearings stiffen."""
    speed = 5000 * 2 * math.pi / 60
    exact = tilt_roots_hz(speed, 0.5, 0.5, 1e5, 1e5)
    errors = []
    for k in (1e7, 1e8, 1e9, 1e10):
        found = model_tilt_modes(studies.build(carried_rotor(bearing_k=k)), speed)
        errors.append(np.max(np.abs(np.array([m.frequency_hz for m in found]) / exact - 1)))
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-3 < errors[0]
