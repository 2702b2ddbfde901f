"""
Engine torque from first principles (rotor_model.engine_excitation).

Closed forms: the slider crank's derivatives (finite differences), the
reciprocating inertia torque series in λ = r/l (Den Hartog / Heywood) with
its O(λ³) convergence, the mean gas torque = indicated work / 4π (∮p dV
integrated independently), the order content of a single and an inline
four-cylinder four-stroke, and a pressure CSV against the same curve in memory.
"""
import math

import numpy as np
import pytest
from rotor_model.cli import main
from rotor_model.config import load_config
from rotor_model.engine_excitation import (
    crank_torque,
    cycle_angles,
    cylinder_pressure,
    EngineExcitation,
    inertia_series,
    piston_kinematics,
    torque_harmonics,
)
from rotor_model.errors import RotorModelError
import yaml

GX160 = {'bore': '68 mm', 'stroke': '45 mm', 'con_rod': '80 mm', 'reciprocating_mass': '0.35 kg',
         'wiebe': {'compression_ratio': 8.5, 'heat_per_cycle': 250.0}}


def test_piston_derivatives_match_finite_differences():
    """ds/dθ and d²s/dθ² of the exact slider crank against central differences of s."""
    theta = np.linspace(-3.0, 3.0, 61)
    h = 1e-4
    s, ds, d2s = piston_kinematics(theta, 0.045, 0.08)
    sp, _, _ = piston_kinematics(theta + h, 0.045, 0.08)
    sm, _, _ = piston_kinematics(theta - h, 0.045, 0.08)
    np.testing.assert_allclose(ds, (sp - sm) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(d2s, (sp - 2 * s + sm) / h ** 2, atol=1e-6)
    assert piston_kinematics(np.array([math.pi]), 0.045, 0.08)[0][0] == pytest.approx(0.045)


def _inertia_sin_coefficients(lam):
    """Sine coefficients of crank orders 1..4 of T_inertia / (m r² Ω²), single cylinder."""
    stroke = 0.05
    exc = EngineExcitation(bore=0.05, stroke=stroke, con_rod=stroke / 2 / lam,
                           reciprocating_mass=1.0, crankcase_pressure=0.0)
    table = torque_harmonics(exc, 1, 4, [1.0])
    r = stroke / 2
    # T = Re(T_n e^{inθ}) = Re T_n cos nθ − Im T_n sin nθ
    return {n: -table[float(n)][0].imag / r ** 2 for n in (1, 2, 3, 4)}, \
        {n: table[float(n)][0].real / r ** 2 for n in (1, 2, 3, 4)}


def test_inertia_torque_matches_the_lambda_series_and_converges():
    """Orders 1..4 equal λ/4, −1/2, −3λ/4, −λ²/4 with an error falling as λ³ (no cos part)."""
    errors = []
    for lam in (0.3, 0.15):
        sin_c, cos_c = _inertia_sin_coefficients(lam)
        err = max(abs(sin_c[n] - inertia_series(n, lam)) for n in (1, 2, 3, 4))
        assert err < 0.35 * lam ** 3          # the next terms are λ³/16 (1st), 9λ³/32 (3rd)
        assert max(abs(v) for v in cos_c.values()) < 1e-9
        errors.append(err)
    assert errors[0] / errors[1] == pytest.approx(8.0, rel=0.25)   # O(λ³)
    # a wrong sign or a missing λ term is far outside the tolerance
    sin_c, _ = _inertia_sin_coefficients(0.3)
    assert sin_c[3] == pytest.approx(-0.75 * 0.3, abs=0.35 * 0.3 ** 3)


def test_mean_gas_torque_is_the_indicated_work_over_four_pi():
    """Mean of T_gas over 720° = ∮(p − p_cc) dV / 4π with V from the piston travel."""
    exc = EngineExcitation.model_validate(GX160)
    theta, gas, _ = crank_torque(exc, 1, 4)
    p = cylinder_pressure(exc, 4)
    area = math.pi * exc.bore ** 2 / 4
    s, _, _ = piston_kinematics(np.r_[theta, 4 * math.pi], exc.stroke, exc.con_rod)
    volume = area * s
    work = np.sum(0.5 * (np.r_[p, p[0]][1:] + p) * np.diff(volume))
    assert work > 100.0                       # a firing cycle does work
    assert gas.mean() == pytest.approx(work / (4 * math.pi), rel=5e-3)
    assert 3e6 < p.max() < 1e7                # 30..100 bar: a spark-ignition engine


def test_single_cylinder_four_stroke_has_half_orders():
    """Gas torque has orders 0.5, 1, 1.5 ...; the inertia torque alone only whole orders."""
    exc = EngineExcitation.model_validate(GX160)
    speed = [3600 * math.pi / 30]
    full = torque_harmonics(exc, 1, 4, speed)
    assert {0.5, 1.0, 1.5, 2.0, 2.5} <= set(full)
    assert abs(full[0.5][0]) > 0.3 * max(abs(v[0]) for v in full.values())
    inertia = torque_harmonics(exc, 1, 4, speed, load=0.0)
    assert all(float(o).is_integer() for o in inertia) and 1.0 in inertia


def test_inline_four_cancels_all_but_the_firing_orders():
    """Four-cylinder inline four-stroke (cranks 0/180/180/0): only orders 2, 4, 6 ... remain."""
    exc = EngineExcitation.model_validate({**GX160, 'firing_order': [1, 3, 4, 2]})
    speed = [3000 * math.pi / 30]
    single = torque_harmonics(EngineExcitation.model_validate(GX160), 1, 4, speed)
    for load in (0.0, 1.0):                     # inertia alone, and gas + inertia
        four = torque_harmonics(exc, 4, 4, speed, load=load)
        assert sorted(four) == [2.0, 4.0, 6.0, 8.0, 10.0, 12.0]
    four = torque_harmonics(exc, 4, 4, speed)
    # the firing order adds in phase: 4 x the single cylinder's order 2 and 4
    for order in (2.0, 4.0):
        assert abs(four[order][0]) == pytest.approx(4 * abs(single[order][0]), rel=1e-9)


def test_pressure_csv_gives_the_same_harmonics(tmp_path):
    """A CSV of the Wiebe curve in bar gives the Wiebe harmonics (interpolation only)."""
    exc = EngineExcitation.model_validate(GX160)
    theta = np.degrees(cycle_angles(4))
    p = cylinder_pressure(exc, 4)
    path = tmp_path / 'p.csv'
    # from -360 to +360 deg around firing TDC: any range covering one cycle is accepted
    shifted = np.r_[theta[1440:] - 720.0, theta[:1440]]
    values = np.r_[p[1440:], p[:1440]]
    rows = ['crank_angle_deg,pressure_bar'] + [
        f'{a:.3f},{v / 1e5:.12g}' for a, v in zip(shifted, values)]
    path.write_text('\n'.join(rows))
    csv_exc = EngineExcitation.model_validate({**GX160, 'wiebe': None,
                                               'pressure': {'csv': str(path), 'unit': 'bar'}})
    a = torque_harmonics(exc, 1, 4, [300.0])
    b = torque_harmonics(csv_exc, 1, 4, [300.0])
    for order in (0.5, 1.0, 2.0, 4.0):
        assert b[order][0] == pytest.approx(a[order][0], rel=1e-4, abs=1e-6)


def test_config_excitation_is_validated_with_the_path(tmp_path):
    """engine.excitation errors name the field; a valid one reaches the config."""
    rig = yaml.safe_load(open('config/smearf_4hp.yaml', encoding='utf-8'))
    rig['engine'] = {'cylinders': 1, 'strokes': 4, 'excitation': GX160}
    cfg = load_config(rig)
    assert cfg.engine.excitation.bore == pytest.approx(0.068)
    rig['engine']['excitation'] = {**GX160, 'con_rod': '20 mm'}
    with pytest.raises(RotorModelError, match='con_rod'):
        load_config(rig)
    rig['engine']['excitation'] = {**GX160, 'bore': 'wide'}
    with pytest.raises(RotorModelError, match='bore'):
        load_config(rig)


def test_cli_engine_orders_from_first_principles(capsys):
    """engine-orders --engine: harmonics from the slider crank; --output shown in the text."""
    argv = ['engine-orders', 'config/smearf_4hp.yaml', '--engine', 'config/engine_gx160.yaml',
            '--at', 'crank@start', '--reaction', 'engine_block', '--output', 'pb_y',
            '--speeds', '2000:3000:3']
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert 'engine.excitation' in out and 'pb_y' in out
    assert main(argv + ['--json']) == 0
    import json
    doc = json.loads(capsys.readouterr().out)
    assert '0.5' in doc['segments']['crank'] and max(doc['outputs']['pb_y']['0.5']) > 0


def test_simulator_drives_the_crank_with_the_first_principles_torque():
    """The simulator's engine-order lines equal the engine-order response to engine.excitation."""
    from rotor_model.assembly import build_model
    from rotor_model.engine_orders import engine_order_response
    from rotor_monitor.sim.simulator import RigSimulator
    rig = yaml.safe_load(open('config/smearf_4hp.yaml', encoding='utf-8'))
    rig['engine'] = {'cylinders': 1, 'strokes': 4, 'excitation': GX160}
    cfg = load_config(rig)
    sim = RigSimulator(cfg, truth_perturb=0.0)
    rpm = np.array([1800.0, 2700.0])
    tables = sim.response_tables(rpm)
    omega = rpm * math.pi / 30
    reference = engine_order_response(build_model(cfg), 'crank@80 mm', None, omega,
                                      reaction='engine_block', outputs=list(sim.sensors))
    for order in (0.5, 1.5):       # engine orders of the Campbell set (1X is the unbalance)
        k = list(reference.orders).index(order)
        expected = -((order * omega) ** 2)[:, None] * reference.response[k]
        np.testing.assert_allclose(tables[order], expected, rtol=1e-6,
                                   atol=1e-9 * np.abs(expected).max())


def test_cli_bad_engine_file_is_one_line(tmp_path, capsys):
    """A bad --engine field exits 2 naming file and field; so does no table and no excitation."""
    path = tmp_path / 'engine.yaml'
    path.write_text(yaml.safe_dump({'engine': {'cylinders': 1, 'excitation': {
        **GX160, 'stroke': '-3 mm'}}}))
    base = ['engine-orders', 'config/smearf_4hp.yaml', '--at', 'crank@start']
    assert main(base + ['--engine', str(path)]) == 2
    err = capsys.readouterr().err
    assert 'engine.excitation: stroke: Input should be greater than 0' in err
    assert str(path) in err and 'Traceback' not in err
    assert main(base) == 2
    assert 'engine.excitation' in capsys.readouterr().err
