"""Forced response: closed forms (Jeffcott, SDOF), solver paths, FE-model unbalance runs."""
import json

import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.campbell import campbell
from rotor_model.cli import main
from rotor_model.config import load_config
from rotor_model.errors import RotorModelError
from rotor_model.forced import (
    amplification_factor_half_power,
    convert_kind,
    frf,
    harmonic_response,
    pick_peaks,
    response_peaks,
    SpeedTerms,
    Unbalance,
    unbalance_force,
    unbalance_response,
)
from rotor_model.units import RPM_PER_RAD_S
import scipy.sparse as sp
import yaml

# Jeffcott rotor: disk mass, shaft stiffness, viscous damping at the disk.
JEFF_M, JEFF_K, JEFF_C, JEFF_ME = 12.0, 4.0e6, 250.0, 1.0e-4


def jeffcott_closed_form(omega):
    """Complex y response (m) of the Jeffcott rotor to unbalance me at speed ω."""
    amplitude = JEFF_ME * omega ** 2 / np.hypot(JEFF_K - JEFF_M * omega ** 2, JEFF_C * omega)
    lag = np.arctan2(JEFF_C * omega, JEFF_K - JEFF_M * omega ** 2)
    return amplitude * np.exp(-1j * lag)


def test_jeffcott_unbalance_amplitude_and_phase_below_at_above_resonance():
    """Two-plane Jeffcott rotor: |y| and phase lag match the closed form, orbit is circular."""
    M = sp.diags([JEFF_M, JEFF_M])
    C = sp.diags([JEFF_C, JEFF_C])
    K = sp.diags([JEFF_K, JEFF_K])
    wn = np.sqrt(JEFF_K / JEFF_M)
    omega = np.array([0.5, 1.0, 2.0]) * wn
    per_omega2 = JEFF_ME * np.array([1.0, -1j])   # forward rotating load, unit ω²
    x = harmonic_response(M, C, K, per_omega2, omega, [0, 1]) * (omega ** 2)[:, None]
    expected = jeffcott_closed_form(omega)
    np.testing.assert_allclose(np.abs(x[:, 0]), np.abs(expected), rtol=1e-10)
    lag_deg = -np.degrees(np.angle(x[:, 0]))
    np.testing.assert_allclose(lag_deg, -np.degrees(np.angle(expected)), atol=1e-8)
    # Physical statements of the closed form: in phase below, 90° at, ~180° above resonance.
    assert lag_deg[0] < 5.0 and abs(lag_deg[1] - 90.0) < 1e-8 and lag_deg[2] > 170.0
    np.testing.assert_allclose(x[:, 1], -1j * x[:, 0], rtol=1e-12)
    # At resonance the amplitude is me·ω/c.
    assert abs(abs(x[1, 0]) - JEFF_ME * wn / JEFF_C) < 1e-12


def chain(n=120, seed=3):
    """Damped spring-mass chain with gyroscopic-like and circulatory couplings."""
    rng = np.random.default_rng(seed)
    k = rng.uniform(0.5e6, 2.0e6, n + 1)
    m = rng.uniform(0.5, 2.0, n)
    K = sp.diags([-k[1:-1], k[:-1] + k[1:], -k[1:-1]], [-1, 0, 1], format='csr')
    M = sp.diags(m, format='csr')
    C = 2e-5 * K + sp.diags(rng.uniform(0.0, 5.0, n))
    skew = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [-1, 1]) * 0.05
    return M, sp.csr_matrix(C), K, sp.csr_matrix(skew), sp.csr_matrix(skew * 3.0)


def test_direct_solution_equals_dense_solve_with_speed_terms():
    """Sparse per-frequency factorization equals a dense solve with Ω·G and Ω·Krd."""
    M, C, K, G, Krd = chain(40)
    force = np.zeros(40, dtype=complex)
    force[3] = 1.0
    omega = np.linspace(10.0, 2000.0, 17)
    speed = omega * 0.7
    out = [0, 20, 39]
    x = harmonic_response(M, C, K, force, omega, out, SpeedTerms(G, Krd, speed))
    for i, (w, s) in enumerate(zip(omega, speed)):
        Z = (K + s * Krd - w ** 2 * M + 1j * w * (C + s * G)).toarray()
        np.testing.assert_allclose(x[i], np.linalg.solve(Z, force)[out], rtol=1e-9)


def test_modal_superposition_matches_direct_below_retained_modes():
    """40 Ritz vectors reproduce the direct response to 0.1 % in the lowest third of the band."""
    M, C, K, G, Krd = chain()
    force = np.zeros(M.shape[0], dtype=complex)
    force[5] = 1.0
    omega = np.linspace(1.0, 600.0, 150)
    terms = SpeedTerms(G, Krd, 100.0)
    direct = harmonic_response(M, C, K, force, omega, [5, 60], terms)
    modal = harmonic_response(M, C, K, force, omega, [5, 60], terms, method='modal', n_modes=40)
    err = np.abs(modal - direct) / np.abs(direct).max(axis=0)
    assert err.max() < 1e-3, err.max()


def test_kinds_and_peak_tools_on_sdof():
    """SDOF: receptance peak at ωn·√(1−2ζ²), half-power AF = 1/(2ζ), mobility/accelerance."""
    m, k, zeta = 2.0, 8.0e5, 0.02
    c = 2 * zeta * np.sqrt(k * m)
    omega = np.linspace(100.0, 1100.0, 301)
    H = harmonic_response(sp.diags([m]), sp.diags([c]), sp.diags([k]), np.ones(1), omega, [0])
    np.testing.assert_allclose(H[:, 0], 1 / (k - m * omega ** 2 + 1j * c * omega), rtol=1e-12)
    np.testing.assert_allclose(convert_kind(H, omega, 'mobility')[:, 0],
                               1j * omega * H[:, 0], rtol=1e-14)
    np.testing.assert_allclose(convert_kind(H, omega, 'accelerance')[:, 0],
                               -omega ** 2 * H[:, 0], rtol=1e-14)
    peak, idx = pick_peaks(omega, H[:, 0])
    wn = np.sqrt(k / m)
    assert len(peak) == 1
    assert abs(peak[0] / (wn * np.sqrt(1 - 2 * zeta ** 2)) - 1) < 2e-4
    af = amplification_factor_half_power(omega, H[:, 0], idx[0])
    assert abs(af * 2 * zeta - 1) < 0.02


def test_bad_inputs_are_named():
    """Wrong force shape, DOF out of range, unknown method and kind raise RotorModelError."""
    M, C, K, _, _ = chain(10)
    with pytest.raises(RotorModelError, match='force'):
        harmonic_response(M, C, K, np.ones(3), [1.0], [0])
    with pytest.raises(RotorModelError, match='outputs'):
        harmonic_response(M, C, K, np.ones(10), [1.0], [10])
    with pytest.raises(RotorModelError, match='method'):
        harmonic_response(M, C, K, np.ones(10), [1.0], [0], method='fast')
    with pytest.raises(RotorModelError, match='kind'):
        convert_kind(np.ones((1, 1)), [1.0], 'inertance')


def jeffcott_rig():
    """FE Jeffcott rotor: stiff Ø100 mm shaft, central disk, two soft damped bearings."""
    bearing = {'k': {'yy': 1e6, 'zz': 1e6, 'xx': 1e7, 'torsion': 1e4},
               'c': {'yy': 1000.0, 'zz': 1000.0}}
    return {
        'rig': 'Jeffcott',
        'materials': {'steel': {'E': 205e9, 'G': 79e9, 'density': 7850}},
        'shafts': [{'name': 'rotor', 'material': 'steel',
                    'sections': [{'length': 0.2, 'outer_diameter': 0.1, 'elements': 4}]}],
        'disks': [{'name': 'disk', 'at': 'rotor@0.1 m', 'mass': 20.0, 'polar_inertia': 0.05,
                   'diametral_inertia': 0.03}],
        'bearings': [dict(bearing, name='b1', at='rotor@start'),
                     dict(bearing, name='b2', at='rotor@end')],
        'sensors': [{'name': 'disk_y', 'at': 'rotor@0.1 m', 'direction': 'y'},
                    {'name': 'disk_z', 'at': 'rotor@0.1 m', 'direction': 'z'}],
    }


def overhung_rig(speed_ratio=1.0):
    """Overhung-disk rotor with strong gyroscopic forward/backward split."""
    return {
        'rig': 'overhung rotor',
        'materials': {'steel': {'E': 205e9, 'G': 79e9, 'density': 7850}},
        'shafts': [{'name': 'rotor', 'material': 'steel', 'speed_ratio': speed_ratio,
                    'sections': [{'length': 0.4, 'outer_diameter': 0.04, 'elements': 4},
                                 {'length': 0.2, 'outer_diameter': 0.04, 'elements': 2}]}],
        'disks': [{'name': 'wheel', 'at': 'rotor@end', 'mass': 10.0, 'polar_inertia': 0.12,
                   'diametral_inertia': 0.06}],
        'bearings': [
            {'name': 'b1', 'at': 'rotor@start', 'k': {'yy': 5e6, 'zz': 5e6},
             'c': {'yy': 800, 'zz': 800}},
            {'name': 'b2', 'at': 'rotor@0.4 m', 'k': {'yy': 5e6, 'zz': 5e6, 'xx': 1e7,
                                                      'torsion': 1e3},
             'c': {'yy': 800, 'zz': 800}}],
        'operating_range': {'min': '1000 rpm', 'max': '3000 rpm'},
        'sensors': [{'name': 'wheel_y', 'at': 'rotor@end', 'direction': 'y',
                     'unbalance': [{'at': 'rotor@end', 'me': '100 g*mm'}]},
                    {'name': 'wheel_z', 'at': 'rotor@end', 'direction': 'z'}],
    }


def test_fe_jeffcott_rotor_matches_closed_form():
    """FE rotor on soft bearings: unbalance |y|, phase lag and circular forward orbit."""
    model = build_model(load_config(jeffcott_rig()))
    mass, k, c, me = model.total_mass(), 2e6, 2000.0, 1e-4
    wn = np.sqrt(k / mass)
    speeds = np.array([0.5, 1.0, 2.0]) * wn
    x = unbalance_response(model, [Unbalance('rotor@0.1 m', me, 0.0)], speeds,
                           ['disk_y', 'disk_z'])
    expected = me * speeds ** 2 / (k - mass * speeds ** 2 + 1j * c * speeds)
    # The residual is the bending flexibility of the shaft (k_shaft / k_bearings ~ 1e3).
    np.testing.assert_allclose(np.abs(x[:, 0]), np.abs(expected), rtol=1e-3)
    np.testing.assert_allclose(np.degrees(np.angle(x[:, 0])),
                               np.degrees(np.angle(expected)), atol=0.1)
    assert abs(np.degrees(np.angle(x[1, 0])) + 90.0) < 0.1
    np.testing.assert_allclose(x[:, 1], -1j * x[:, 0], rtol=1e-9)


def test_unbalance_response_uses_the_running_speed_system():
    """One speed: equals a dense solve of model.system(Ω) at ω = |r|·Ω with the documented load."""
    model = build_model(load_config(overhung_rig(speed_ratio=-2.0)))
    speed, me, phase = 150.0, 2e-4, 0.7
    force = unbalance_force(model, 'rotor@end', me, phase, speed)
    omega = 2.0 * speed
    fy = force[model.dof('rotor@end', 'y')]
    assert abs(fy - me * omega ** 2 * np.exp(-1j * phase)) < 1e-12 * abs(fy)
    assert abs(force[model.dof('rotor@end', 'z')] - 1j * fy) < 1e-12 * abs(fy)
    M, C, K = model.system(speed)
    Z = (K - omega ** 2 * M + 1j * omega * C).toarray()
    direct = np.linalg.solve(Z, force)[[model.sensor_dof('wheel_y'), model.sensor_dof('wheel_z')]]
    x = unbalance_response(model, [('rotor@end', me, phase)], [speed], ['wheel_y', 'wheel_z'])
    np.testing.assert_allclose(x[0], direct, rtol=1e-9)


@pytest.mark.slow
def test_unbalance_peaks_agree_with_campbell_critical_speeds():
    """Overhung rotor: the 1X forward critical of the Campbell diagram, not the backward one."""
    model = build_model(load_config(overhung_rig()))
    result = campbell(model, np.linspace(0.0, 6000.0, 61) / RPM_PER_RAD_S, 8, [1.0])
    lateral = [c for c in result.critical_speeds if c.family == 'lateral']
    forward = [c for c in lateral if c.whirl == 'forward']
    backward = [c for c in lateral if c.whirl == 'backward']
    assert len(forward) == 1 and len(backward) == 1
    rpm = np.linspace(100.0, 6000.0, 600)
    x = unbalance_response(model, model.config.sensors[0].unbalance, rpm / RPM_PER_RAD_S,
                           ['wheel_y'])
    peaks = response_peaks(rpm, x[:, 0], result.operating_range_rpm)
    assert len(peaks) == 1
    peak, critical = peaks[0], forward[0]
    assert abs(peak.rpm / critical.rpm - 1) < 0.005
    assert abs(peak.rpm / backward[0].rpm - 1) > 0.1
    assert abs(peak.amplification_factor / critical.amplification_factor - 1) < 0.1
    assert abs(peak.actual_margin_pct - critical.actual_margin_pct) < 0.2
    assert abs(peak.required_margin_pct - critical.required_margin_pct) < 0.5


def test_model_frf_kinds_and_mixed_speed_ratio_error():
    """Model FRF: accelerance = −ω²·receptance; unbalances at two speed ratios are refused."""
    model = build_model(load_config(overhung_rig()))
    f = np.linspace(5.0, 200.0, 40)
    rec = frf(model, 'rotor@end:y', ['wheel_y', 'rotor@0.2 m:z'], f, 2000 / RPM_PER_RAD_S)
    acc = frf(model, 'rotor@end:y', ['wheel_y', 'rotor@0.2 m:z'], f, 2000 / RPM_PER_RAD_S,
              kind='accelerance')
    np.testing.assert_allclose(acc, -(2 * np.pi * f[:, None]) ** 2 * rec, rtol=1e-12)
    cfg = overhung_rig()
    cfg['shafts'].append({'name': 'gear', 'material': 'steel', 'speed_ratio': 2.0,
                          'sections': [{'length': 0.1, 'outer_diameter': 0.03}]})
    model = build_model(load_config(cfg))
    with pytest.raises(RotorModelError, match='speed_ratio'):
        unbalance_response(model, [('rotor@end', 1e-4, 0), ('gear@end', 1e-4, 0)], [100.0],
                           ['wheel_y'])


def test_frf_and_unbalance_cli_json(capsys, tmp_path):
    """CLI JSON contracts: frf equals the library; unbalance peaks and 0-pk amplitudes."""
    path = tmp_path / 'overhung.yaml'
    path.write_text(yaml.safe_dump(overhung_rig()))
    assert main(['frf', str(path), '--input', 'rotor@end:y', '--output', 'wheel_y,wheel_z',
                 '--freqs', '5:100:20', '--speed', '1500', '--kind', 'mobility',
                 '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['kind'] == 'mobility' and doc['speed_rpm'] == 1500
    model = build_model(load_config(overhung_rig()))
    h = frf(model, 'rotor@end:y', ['wheel_z'], doc['frequency_hz'], 1500 / RPM_PER_RAD_S,
            'mobility')[:, 0]
    got = np.array(doc['outputs']['wheel_z']['real']) + 1j * np.array(
        doc['outputs']['wheel_z']['imag'])
    np.testing.assert_allclose(got, h, rtol=1e-12)
    assert main(['unbalance', str(path), '--speeds', '100:6000:300', '--json',
                 '--plot', str(tmp_path / 'runup.png')]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc['responses']) == {'wheel_y'}
    assert [p['sensor'] for p in doc['peaks']] == ['wheel_y']
    peak = doc['peaks'][0]
    assert peak['amplitude_0pk_m'] == pytest.approx(max(doc['responses']['wheel_y'][
        'amplitude_0pk_m']), rel=1e-12)
    assert peak['amplitude_pkpk_m'] == pytest.approx(2 * peak['amplitude_0pk_m'])
    assert (tmp_path / 'runup.png').stat().st_size > 10000
    assert main(['unbalance', str(path), '--at', 'rotor@0.5 m', '--me', '1e-4',
                 '--speeds', '100:6000:50', '--output', 'wheel_y']) == 0
    assert 'rotor@0.5 m' in capsys.readouterr().out
    assert main(['unbalance', str(path), '--at', 'rotor@end', '--speeds', '0:10:3']) == 2
    assert '--me' in capsys.readouterr().err
