"""
The reduced eq. 5 U-joint model against an independent physical-coordinate model.

Reference: the torsion DOF of a small two-shaft FE driveline integrated with
scipy solve_ivp in physical coordinates, with the compliant joint linearised
directly (twist φ_out - h'(t) φ_in, h' the joint's instantaneous speed ratio)
and the kinematic inertia torque -M θ̈_kin as load. The module instead uses
the scaled coordinates r = φ/ρ, a truncated modal basis and Hill's method or
Floquet theory, so agreement checks the whole chain.
"""
import copy
import json
import math

from helpers import SMALL
import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.config import load_config
from rotor_model.errors import RotorModelError
from rotor_model.forced import unbalance_response
from rotor_model.ujoint import speed_ratio, speed_ratio_slope
from rotor_model.ujoint_dynamics import (
    build_ujoint_model,
    driveline_kinematics,
    modal_basis,
    stability_map,
    torsional_criticals,
)
from scipy.integrate import solve_ivp
import yaml


def small_model(load_inertia=None, load_damping=None, drive_damping=None, **changes):
    """Build the small driveline; ``changes`` go to the U-joint coupling."""
    cfg = copy.deepcopy(SMALL)
    cfg['couplings'][0].update(changes)
    if drive_damping is not None:
        cfg['bearings'][0]['c']['torsion'] = drive_damping
    if load_inertia is not None:
        cfg['disks'][1]['polar_inertia'] = load_inertia
    if load_damping is not None:
        cfg['bearings'][2]['c']['torsion'] = load_damping
    return build_model(load_config(cfg))


def physical_torsion(model, speed, forced=True):
    """
    Torsion-only physical model of the one U-joint: (rx DOF, A(t), f(t)) with y' = A y + f.

    Joint torque k_t (φ_o - h' φ_i) + c_t d/dt(φ_o - h' φ_i), reaction h' times it
    on the input; inertia torque -J θ̈ on the driven shaft; h' from the closed-form
    Cardan relation at the drive angle Ω_0 t (joint phase 0).
    """
    rx = np.array([i for i, n in enumerate(model.dofs.names) if n.endswith(':rx')])
    m = model.M[rx][:, rx].toarray()
    k = model.K[rx][:, rx].toarray()
    c = model.C[rx][:, rx].toarray()
    link = driveline_kinematics(model).joints[0]
    beta = link.joint.misalignment
    i, o = (int(np.flatnonzero(rx == d)[0]) for d in (link.input_dof, link.output_dof))
    kt, ct = -k[i, o], -c[i, o]
    pattern = np.zeros_like(k)
    pattern[np.ix_([i, o], [i, o])] = [[1, -1], [-1, 1]]
    k_base, c_base = k - kt * pattern, c - ct * pattern
    driven = np.array(['driven@' in model.dofs.names[d] for d in rx], dtype=float)
    n = rx.size
    m_inv = np.linalg.inv(m)

    def state(t):
        h = speed_ratio(speed * t, beta)
        dh = speed * speed_ratio_slope(speed * t, beta)
        kk, cc = k_base.copy(), c_base.copy()
        joint = np.array([[h * h, -h], [-h, 1.0]])
        kk[np.ix_([i, o], [i, o])] += kt * joint + ct * np.array([[h * dh, 0], [-dh, 0]])
        cc[np.ix_([i, o], [i, o])] += ct * joint
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n], a[n:, n:] = -m_inv @ kk, -m_inv @ cc
        f = np.zeros(2 * n)
        if forced:
            f[n:] = -driven * speed * dh
        return a, f
    return rx, state


def _solve(state, t_end, y0, t_eval=None):
    """Integrate y' = A(t) y + f(t) with DOP853 (an explicit reference integrator)."""
    sol = solve_ivp(lambda t, y: state(t)[0] @ y + state(t)[1], (0.0, t_end), y0,
                    method='DOP853', rtol=1e-9, atol=1e-15, t_eval=t_eval)
    assert sol.success
    return sol


def physical_monodromy(state, period):
    """Monodromy (2n, 2n) and forced one-period end state (2n,) by solve_ivp from y = 0."""
    n2 = state(0.0)[0].shape[0]

    def rhs(t, y):
        a, f = state(t)
        block = y.reshape(n2, n2 + 1)
        out = a @ block
        out[:, -1] += f
        return out.ravel()
    start = np.hstack([np.eye(n2), np.zeros((n2, 1))]).ravel()
    sol = solve_ivp(rhs, (0.0, period), start, method='DOP853', rtol=1e-9, atol=1e-15)
    end = sol.y[:, -1].reshape(n2, n2 + 1)
    return end[:, :-1], end[:, -1]


@pytest.mark.slow
def test_harmonic_balance_matches_time_integration_of_fe_driveline():
    """Reduced Hill solution (5 harmonics of 2Ω) equals the physical steady state within 1 %."""
    model = small_model(load_damping=2.0)
    speed = 70.0
    reduced = build_ujoint_model(model, modal_basis(model, count=100), harmonics=5)
    assert 2 in reduced.mass and 4 in reduced.mass     # eq. 5: M_s, M_c at 2Ω, and 4Ω
    rx, state = physical_torsion(model, speed)
    period = 2 * math.pi / speed
    # The periodic orbit of the integrated system: x0 = Φ x0 + x_forced(T).
    monodromy, forced = physical_monodromy(state, period)
    x0 = np.linalg.solve(np.eye(forced.size) - monodromy, forced)
    t = np.linspace(0.0, period, 96, endpoint=False)
    phi = _solve(state, period, x0, t).y[:rx.size].T
    _, q = reduced.response(speed, dofs=rx, samples=96)
    peak = np.max(np.abs(phi), axis=0)
    driven = peak > 0.2 * peak.max()
    assert peak.max() > 1e-4
    err = np.max(np.abs(q - phi), axis=0)
    assert np.all(err[driven] < 0.01 * peak[driven])


def parametric_model():
    """Light damping and 30 deg: the load mode goes parametrically unstable near Ω_0 = ω."""
    model = small_model(load_inertia='0.2 kg*m^2', load_damping=0.0, drive_damping=0.2,
                        misalignment_angle='30 deg', damping={'torsional': 0.0})
    basis = modal_basis(model, count=20, max_frequency_hz=1000.0)
    return model, basis, build_ujoint_model(model, basis, harmonics=5)


@pytest.mark.slow  # six time integrations: ~30 s together
@pytest.mark.parametrize('fraction, grows', [(0.5, True), (0.9, False), (0.97, True),
                                             (1.0, True), (1.04, True), (1.1, False)])
def test_stability_boundary_matches_time_integration_growth(fraction, grows):
    """
    Stable/unstable verdict and growth per period agree with solve_ivp of the physical model.

    Speeds across the principal region Ω_0 ≈ ω_t of the load mode at 30° and
    the second region Ω_0 ≈ ω_t/2: the integrated growth over one period (the
    physical monodromy) has the same spectral radius within 0.01 % where it
    grows, and both are stable outside the regions.
    """
    model, basis, reduced = parametric_model()
    speed = fraction * float(basis.omega[0])
    result = reduced.floquet(speed)
    _, state = physical_torsion(model, speed, forced=False)
    monodromy, _ = physical_monodromy(state, math.pi / speed)
    radius = np.max(np.abs(np.linalg.eigvals(monodromy)))
    assert (radius > 1.0 + 1e-6) == grows
    assert (result.spectral_radius > 1.0 + 1e-6) == grows
    if grows:
        assert result.spectral_radius == pytest.approx(radius, rel=1e-4)


def three_shaft_config(phase_deg):
    """Drive, intermediate and driven shafts joined by two 10° U-joints (Z arrangement)."""
    cfg = copy.deepcopy(SMALL)
    cfg['shafts'].insert(1, {'name': 'middle', 'material': 'steel', 'sections': [
        {'length': '400 mm', 'outer_diameter': '30 mm', 'elements': 2}]})
    cfg['bearings'].append({'name': 'b4', 'at': 'middle@200 mm', 'k': {'yy': 1e7, 'zz': 1e7},
                            'c': {'yy': 200.0, 'zz': 200.0}})
    cfg['couplings'] = [
        {'name': 'uj1', 'between': ['drive@end', 'middle@start'], 'model': 'ujoint',
         'misalignment_angle': '10 deg', 'geometry': {'torsional': '2e4 N*m/rad'}},
        {'name': 'uj2', 'between': ['middle@end', 'driven@start'], 'model': 'ujoint',
         'misalignment_angle': '-10 deg', 'phase': f'{phase_deg} deg',
         'geometry': {'torsional': '2e4 N*m/rad'}}]
    return cfg


def test_kinematic_tree_follows_couplings():
    """Both joints are found in order; each shaft carries the joints upstream of it."""
    model = build_model(load_config(three_shaft_config(0.0)))
    kin = driveline_kinematics(model)
    assert kin.reference == 'drive'
    assert [(j.name, j.input_shaft, j.output_shaft) for j in kin.joints] == [
        ('uj1', 'drive', 'middle'), ('uj2', 'middle', 'driven')]
    assert [len(kin.paths[s]) for s in ('drive', 'middle', 'driven')] == [0, 1, 2]
    reverse = driveline_kinematics(model, reference='driven')
    assert [(j.input_shaft, j.output_shaft) for j in reverse.joints] == [
        ('driven', 'middle'), ('middle', 'drive')]


@pytest.mark.parametrize('phase_deg, cancels', [(0.0, True), (90.0, False)])
def test_z_arrangement_cancels_the_load_speed_fluctuation(phase_deg, cancels):
    """
    Correct phasing leaves the load turning uniformly, vibration included.

    The intermediate shaft still fluctuates at 2x (its inertia torque excites
    the driveline a little); the load's 2x absolute speed must stay below 1 %
    of the intermediate shaft's when phased, and exceed 1.5 times one joint's
    kinematic 2x when 90° out (kinematically it doubles).
    """
    model = build_model(load_config(three_shaft_config(phase_deg)))
    reduced = build_ujoint_model(model, modal_basis(model, count=24), harmonics=3)
    dofs = [model.dof('driven@end', 'rx'), model.dof('middle@200 mm', 'rx')]
    _, spin = reduced.total_speed(70.0, dofs)
    second = 2 * np.abs(np.fft.rfft(spin, axis=0)[2]) / spin.shape[0]
    one_joint = 70.0 * 0.015309          # rad/s: the kinematic 2x of one 10° joint
    if cancels:
        assert second[1] == pytest.approx(one_joint, rel=0.05)
        assert second[0] < 0.01 * second[1]
    else:
        assert second[0] > 1.5 * one_joint


def test_torsional_criticals_are_the_torsion_eigenfrequencies():
    """The torsional modes picked out equal the rx-block eigenfrequencies; rpm = 60 f / order."""
    model = small_model()
    crit = torsional_criticals(model, modal_basis(model, count=100), orders=(2, 4))
    rx = np.array([i for i, n in enumerate(model.dofs.names) if n.endswith(':rx')])
    w2 = np.linalg.eigvals(np.linalg.solve(model.M[rx][:, rx].toarray(),
                                           model.K[rx][:, rx].toarray()))
    lowest = np.sort(np.sqrt(w2.real))[:2] / (2 * math.pi)
    found = sorted({round(c['frequency_hz'], 6) for c in crit})[:2]
    np.testing.assert_allclose(found, lowest, rtol=1e-8)
    for c in crit:
        assert c['rpm'] == pytest.approx(60.0 * c['frequency_hz'] / c['order'])


@pytest.mark.slow
def test_stability_map_finds_the_principal_region():
    """On a speed grid across Ω_0 = ω_t the unstable range appears at 30° and not at 0°."""
    model, basis, _ = parametric_model()
    w = float(basis.omega[0])
    chart = stability_map(model, np.radians([0.0, 30.0]), w * np.linspace(0.9, 1.1, 11), basis,
                          harmonics=3)
    assert chart.ranges[0] == []
    (low, high), = chart.ranges[1]
    rpm = w * 60 / (2 * math.pi)
    assert low < rpm < high


def test_ujoint_on_geared_shaft_is_rejected():
    """A U-joint on a shaft that does not turn at the reference speed names the coupling."""
    cfg = copy.deepcopy(SMALL)
    cfg['shafts'][0]['speed_ratio'] = 2.0
    model = build_model(load_config(cfg))
    with pytest.raises(RotorModelError, match=r'couplings\[0\] \(uj\).*speed_ratio 2'):
        driveline_kinematics(model)


def test_bad_reference_shaft_is_rejected():
    """An unknown reference shaft lists the shafts."""
    with pytest.raises(RotorModelError, match="'nope'.*drive"):
        driveline_kinematics(small_model(), reference='nope')


def _run_cli(argv, capsys):
    from rotor_model.cli import main
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.slow
def test_cli_ujoint_json_contract(tmp_path, capsys):
    """``rotor-model ujoint --json`` follows the segments/harmonics contract of the issue."""
    path = tmp_path / 'rig.yaml'
    path.write_text(yaml.safe_dump(three_shaft_config(90.0)))
    code, out, _ = _run_cli(['ujoint', str(path), '--json', '--speed', '600',
                             '--plot', str(tmp_path / 'uj.png')], capsys)
    assert code == 0
    doc = json.loads(out)
    segs = {s['shaft']: s for s in doc['segments']}
    assert set(segs) == {'drive', 'middle', 'driven'}
    two = segs['middle']['harmonics'][0]
    assert two['order'] == 2.0 and set(two) == {'order', 'cos', 'sin', 'amplitude'}
    assert two['amplitude'] == pytest.approx(0.015309, abs=5e-7)
    assert segs['middle']['speed_ratio_min'] == pytest.approx(math.cos(math.radians(10)))
    assert segs['driven']['harmonics'][0]['amplitude'] == pytest.approx(0.0306, rel=0.01)
    assert doc['floquet']['stable'] in (True, False)
    assert (tmp_path / 'uj.png').stat().st_size > 10000


@pytest.mark.slow
def test_cli_ujoint_stability_reports_range(tmp_path, capsys):
    """``rotor-model ujoint-stability`` lists the principal unstable range of the rig."""
    cfg = copy.deepcopy(SMALL)
    cfg['disks'][1]['polar_inertia'] = '0.2 kg*m^2'
    cfg['bearings'][2]['c']['torsion'] = 0.0
    cfg['bearings'][0]['c']['torsion'] = 0.2
    cfg['couplings'][0]['damping'] = {'torsional': 0.0}
    path = tmp_path / 'rig.yaml'
    path.write_text(yaml.safe_dump(cfg))
    code, out, _ = _run_cli(['ujoint-stability', str(path), '--misalignment', '0:30:2',
                             '--speeds', '690:830:8', '--modes', '12', '--json',
                             '--plot', str(tmp_path / 'st.png')], capsys)
    assert code == 0
    doc = json.loads(out)
    ranges = doc['unstable_ranges']
    assert [r['misalignment_deg'] for r in ranges] == [pytest.approx(30.0)]
    assert ranges[0]['kind'] == 'parametric' and ranges[0]['mechanism'] == 'Floquet (parametric)'
    best = ranges[0]['candidates'][0]
    assert (best['order'], best['k'], best['modes']) == (2, 1, [0, 0])
    assert (tmp_path / 'st.png').exists()


def test_cli_bad_misalignment_is_a_clear_error(tmp_path, capsys):
    """A malformed --misalignment exits 2 naming the option, no traceback."""
    path = tmp_path / 'rig.yaml'
    path.write_text(yaml.safe_dump(SMALL))
    code, _, err = _run_cli(['ujoint-stability', str(path), '--misalignment', '0:90:3'],
                            capsys)
    assert code == 2 and '--misalignment' in err and 'Traceback' not in err


def test_aligned_unbalance_response_equals_forced_response():
    """At zero misalignment the eq. 5 F_imb response equals the synchronous unbalance response."""
    model = small_model(misalignment_angle=0.0)
    station, me, phase, speed = 'driven@end', 1e-4, 0.4, 300.0
    reduced = build_ujoint_model(model, modal_basis(model, count=100), harmonics=2,
                                 unbalance=[(station, me, phase)])
    dofs = [model.dof(station, 'y'), model.dof(station, 'z'), model.dof('drive@end', 'y')]
    _, q = reduced.response(speed, dofs=dofs)
    ours = 2 * np.fft.rfft(q, axis=0)[1] / q.shape[0]
    reference = unbalance_response(model, [(station, me, phase)], [speed], dofs)[0]
    np.testing.assert_allclose(ours, reference, rtol=1e-6, atol=1e-6 * np.abs(reference).max())
