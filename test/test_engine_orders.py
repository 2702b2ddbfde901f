"""Engine-order response: two-inertia closed form, order tables, firing sums, block reaction."""
import json

import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.cli import main
from rotor_model.config import load_config
from rotor_model.engine_orders import (
    engine_order_response,
    engine_orders,
    engine_torques,
    EngineHarmonic,
    major_orders,
    read_harmonics,
    torsional_links,
)
from rotor_model.errors import RotorModelError
import yaml

RPM = 30 / np.pi
STUB_D, STUB_L, DENSITY = 0.2, 0.01, 7850.0   # stubs ~6e4 times stiffer than the coupling
J_ENGINE, J_DYNO, K_COUPLING, C_COUPLING = 0.5, 1.5, 2.0e4, 3.0


def two_inertia_rig(with_block=False):
    """Engine and dyno inertias on stiff stubs joined by a soft torsional coupling."""
    stub = [{'length': STUB_L, 'outer_diameter': STUB_D, 'elements': 1}]
    bearing = {'k': {'yy': 1e8, 'zz': 1e8, 'xx': 1e8}}
    cfg = {
        'rig': 'two inertias',
        'materials': {'steel': {'E': 205e9, 'G': 79e9, 'density': DENSITY}},
        'shafts': [{'name': 'crank', 'material': 'steel', 'start': 0.0, 'sections': stub},
                   {'name': 'dyno', 'material': 'steel', 'sections': stub}],
        'disks': [{'name': 'flywheel', 'at': 'crank@start', 'mass': 5.0,
                   'polar_inertia': J_ENGINE},
                  {'name': 'rotor', 'at': 'dyno@end', 'mass': 15.0, 'polar_inertia': J_DYNO}],
        'bearings': [dict(bearing, name='b1', at='crank@start'),
                     dict(bearing, name='b2', at='dyno@end')],
        'couplings': [{'name': 'c1', 'between': ['crank@end', 'dyno@start'],
                       'stiffness': {'torsional': K_COUPLING, 'radial': 1e7, 'angular': 1e4,
                                     'axial': 1e7},
                       'damping': {'torsional': C_COUPLING}}],
        'engine': {'cylinders': 1, 'strokes': 4},
        'sensors': [{'name': 'fly_rx', 'at': 'crank@start', 'direction': 'rx'}],
    }
    if with_block:
        cfg['bearings'][0] = {'name': 'b1', 'at': 'crank@start', 'to': 'block',
                              'k': {'yy': 1e8, 'zz': 1e8, 'xx': 1e8}}
        cfg['bodies'] = [{'name': 'block', 'mass': 40.0, 'center_of_gravity': [0.0, 0.0, 0.1],
                          'inertia': {'xx': 0.8, 'yy': 1.0, 'zz': 1.0},
                          'mounts': [{'at': [x, y, 0.0], 'stiffness': {'x': 3e5, 'y': 3e5,
                                                                       'z': 5e5}}
                                     for x in (-0.1, 0.1) for y in (-0.12, 0.12)]}]
        cfg['sensors'].append({'name': 'block_y', 'at': 'block', 'direction': 'y'})
    return cfg


def coupling_torque_closed_form(torque, omega):
    """Torque (N·m phasor) in the coupling of the 2-DOF torsional system at ω."""
    stub = DENSITY * np.pi * STUB_D ** 4 / 32 * STUB_L
    j1, j2 = J_ENGINE + stub, J_DYNO + stub
    k = K_COUPLING + 1j * omega * C_COUPLING
    return -j2 * k * torque / (omega ** 2 * j1 * j2 - k * (j1 + j2))


def test_two_inertia_coupling_torque_matches_closed_form():
    """Half- and first-order torque in the coupling across the resonance, within 0.5 %."""
    model = build_model(load_config(two_inertia_rig()))
    table = [EngineHarmonic(0.5, 40.0), EngineHarmonic(1.0, 25.0, phase_rad=0.3)]
    speeds = np.linspace(200.0, 6000.0, 59) / RPM
    result = engine_order_response(model, 'crank@start', table, speeds)
    coupling = [k for k, link in enumerate(result.links) if link.name == 'coupling c1']
    assert len(coupling) == 1
    for o, h in enumerate(table):
        omega = h.order * speeds
        expected = coupling_torque_closed_form(h.amplitude_nm * np.exp(1j * h.phase_rad), omega)
        got = result.torque_nm[o, :, coupling[0]]
        np.testing.assert_allclose(np.abs(got), np.abs(expected), rtol=2e-3)
        np.testing.assert_allclose(np.angle(got * np.conj(expected)), 0.0, atol=2e-3)
    summary = result.segment_torque_nm()
    assert set(summary) == {'crank', 'dyno', 'c1'}
    # The resonance (ωn = sqrt(k (J1+J2) / J1 J2)) is where the half order peaks.
    j1, j2 = J_ENGINE, J_DYNO
    wn = np.sqrt(K_COUPLING * (j1 + j2) / (j1 * j2))
    peak_rpm = result.speeds_rpm[np.argmax(summary['c1'][0])]
    assert abs(peak_rpm - 2 * wn * RPM) < 100.0
    np.testing.assert_allclose(result.total_torque_nm()[:, coupling[0]],
                               np.abs(result.torque_nm[:, :, coupling[0]]).sum(axis=0))


def test_orders_tables_and_firing():
    """Orders of 2/4-stroke engines, load scaling, even-firing sums, malformed tables."""
    np.testing.assert_allclose(engine_orders(1, 4, 2.0), [0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(engine_orders(3, 2, 3.0), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(major_orders(4, 4, 6.0), [2.0, 4.0, 6.0])
    table = read_harmonics([{'order': 2, 'amplitude': '30 N*m', 'amplitude_no_load': 10},
                            {'order': 1, 'amplitude': 12.0, 'phase': '90 deg'}])
    half_load = engine_torques(table, 4, 4, load=0.5, per_cylinder=True)
    assert abs(half_load[2.0] - 4 * 20.0) < 1e-9
    assert abs(half_load[1.0]) < 1e-9
    full = engine_torques(table, 1, 4)
    assert abs(full[1.0] - 12j) < 1e-9
    with pytest.raises(RotorModelError, match='not a multiple of 1'):
        engine_torques([EngineHarmonic(0.5, 1.0)], 2, 2)
    with pytest.raises(RotorModelError, match=r'harmonics\[0\]'):
        read_harmonics([{'order': 1}])
    with pytest.raises(RotorModelError, match=r'amplitude'):
        read_harmonics([{'order': 1, 'amplitude': '3 m'}])


def test_links_name_every_torsional_spring():
    """Shaft elements and the coupling are links; their stiffness is what K holds."""
    model = build_model(load_config(two_inertia_rig()))
    links = torsional_links(model)
    assert [link.segment for link in links] == ['crank', 'c1', 'dyno']
    stub_k = 79e9 * np.pi * STUB_D ** 4 / 32 / STUB_L
    assert -model.K[links[0].dof_a, links[0].dof_b] == pytest.approx(stub_k, rel=1e-9)
    assert -model.K[links[1].dof_a, links[1].dof_b] == pytest.approx(K_COUPLING, rel=1e-12)


def test_block_reaction_couples_into_lateral_motion():
    """The reaction torque on a block whose CG sits above its mounts moves the block sideways."""
    model = build_model(load_config(two_inertia_rig(with_block=True)))
    speeds = np.linspace(500.0, 4000.0, 8) / RPM
    table = [EngineHarmonic(0.5, 40.0)]
    free = engine_order_response(model, 'crank@start', table, speeds, outputs=['block_y'])
    held = engine_order_response(model, 'crank@start', table, speeds, reaction='block',
                                 outputs=['block_y'])
    assert np.abs(held.response).min() > 1e6 * max(np.abs(free.response).max(), 1e-30)
    with pytest.raises(RotorModelError, match='speeds'):
        engine_order_response(model, 'crank@start', table, [0.0])


def test_engine_orders_cli(tmp_path, capsys):
    """CLI: per-segment torque per order in JSON equals the library; bad table is exit 2."""
    config = tmp_path / 'rig.yaml'
    config.write_text(yaml.safe_dump(two_inertia_rig()))
    table = tmp_path / 'harmonics.yaml'
    table.write_text('harmonics:\n  - {order: 0.5, amplitude: 40 N*m, amplitude_no_load: 8}\n'
                     '  - {order: 1, amplitude: 25 N*m}\n')
    assert main(['engine-orders', str(config), '--at', 'crank@start', '--harmonics', str(table),
                 '--speeds', '500:5000:10', '--load', '0.5', '--json',
                 '--plot', str(tmp_path / 'eo.png')]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['orders'] == [0.5, 1.0] and set(doc['segments']) == {'crank', 'c1', 'dyno'}
    speeds = np.linspace(500.0, 5000.0, 10) / RPM
    expected = np.abs(coupling_torque_closed_form(8 + 0.5 * (40 - 8), 0.5 * speeds))
    np.testing.assert_allclose(doc['segments']['c1']['0.5'], expected, rtol=2e-3)
    assert (tmp_path / 'eo.png').stat().st_size > 10000
    table.write_text('harmonics:\n  - {order: 0.75, amplitude: 1}\n')
    assert main(['engine-orders', str(config), '--at', 'crank@start', '--harmonics',
                 str(table), '--speeds', '500:5000:10']) == 2
    assert 'not a multiple of 0.5' in capsys.readouterr().err
