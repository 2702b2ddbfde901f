"""
``rotor-model ujoint --speed``: the eq. 5 steady state the command prints.

Checked against the library call on the shipped SmEARF rig and against two
hand-derived 2-DOF closed forms on a driveline whose shafts are stiff and
light: the torsional pair (drive inertia on the speed controller's torsion
spring, load inertia behind the U-joint's torsion spring) driven by the
Cardan joint's kinematic inertia torque, and the drive disk's translation
(y, z) on two bearings driven by its unbalance (F_imb).
"""
import copy
import json
import math
import pathlib

import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.cli import main
from rotor_model.config import load_config
from rotor_model.ujoint_dynamics import build_ujoint_model, modal_basis
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMEARF = ROOT / 'config' / 'smearf_4hp.yaml'

J1, J2 = 0.05, 0.02            # kg*m^2: drive and load polar inertia
K1, C1 = 5000.0, 1.0           # N*m/rad, N*m*s/rad: speed controller's torsion spring
K2, C2 = 2000.0, 0.5           # U-joint torsion spring and damper
M1, KB, CB = 4.0, 2e6, 300.0   # drive disk mass (kg), each bearing's k (N/m) and c (N*s/m)
BETA = math.radians(5.0)

TWO_DOF = {
    'rig': 'two 2-DOF closed forms behind a U-joint',
    # stiff, nearly massless shafts: only the disks carry inertia
    'materials': {'light': {'E': 205e9, 'G': 79e9, 'density': 1.0}},
    'shafts': [
        {'name': 'drive', 'material': 'light',
         'sections': [{'length': '100 mm', 'outer_diameter': '100 mm', 'elements': 2}]},
        {'name': 'driven', 'material': 'light',
         'sections': [{'length': '50 mm', 'outer_diameter': '100 mm', 'elements': 1}]},
    ],
    'disks': [
        {'name': 'drive_disk', 'at': 'drive@50 mm', 'mass': M1, 'polar_inertia': J1,
         'diametral_inertia': 0.03},
        {'name': 'load', 'at': 'driven@end', 'mass': 1.0, 'polar_inertia': J2},
    ],
    'bearings': [
        {'name': 'b1', 'at': 'drive@start', 'k': {'yy': KB, 'zz': KB, 'xx': 1e8, 'torsion': K1},
         'c': {'yy': CB, 'zz': CB, 'torsion': C1}},
        {'name': 'b2', 'at': 'drive@end', 'k': {'yy': KB, 'zz': KB}, 'c': {'yy': CB, 'zz': CB}},
        {'name': 'b3', 'at': 'driven@start', 'k': {'yy': 1e8, 'zz': 1e8, 'xx': 1e8}},
        {'name': 'b4', 'at': 'driven@end', 'k': {'yy': 1e8, 'zz': 1e8}},
    ],
    'couplings': [
        {'name': 'uj', 'between': ['drive@end', 'driven@start'], 'model': 'ujoint',
         'misalignment_angle': '5 deg', 'phase': 0.0,
         'geometry': {'torsional': K2, 'radial': 1.0, 'axial': 1.0},
         'damping': {'torsional': C2}},
    ],
}


def _cli_json(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)


def _amplitudes(doc):
    return {r['sensor']: {o['order']: o['amplitude'] for o in r['orders']}
            for r in doc['response']}


@pytest.mark.slow
def test_cli_response_equals_library_on_smearf(capsys):
    """The command's spindle rx 2X at 2100 rpm is the library's (it printed 0 before)."""
    doc = _cli_json(['ujoint', str(SMEARF), '--speed', '2100', '--json',
                     '--output', 'spindle@start:rx,pb_y'], capsys)
    ours = _amplitudes(doc)['spindle@start:rx']
    model = build_model(load_config(SMEARF))
    reduced = build_ujoint_model(model, modal_basis(model, 30), 4)
    dof = model.dof('spindle@start', 'rx')
    _, q = reduced.response(2100 / 60 * 2 * math.pi, dofs=[dof])
    spectrum = 2 * np.abs(np.fft.rfft(q[:, 0])) / q.shape[0]
    # 5.9e-5 rad with the 0.045 kg*m^2 flywheel (1.7e-2 with the former 0.02): not zero
    assert spectrum[2] > 1e-6 and ours[2.0] > 1e-6
    assert ours[2.0] == pytest.approx(spectrum[2], rel=1e-6)
    assert ours[4.0] == pytest.approx(spectrum[4], rel=1e-6)


def _torsion_closed_form(speed):
    """|φ_load| (rad) at 2Ω of the 2-DOF torsion pair forced by -J2 θ̈_kin, first order in q."""
    q = (1 - math.cos(BETA)) / (1 + math.cos(BETA))
    w = 2 * speed
    k = np.array([[K1 + K2, -K2], [-K2, K2]])
    c = np.array([[C1 + C2, -C2], [-C2, C2]])
    m = np.diag([J1, J2])
    # θ_out = Ωt + q sin 2Ωt + O(q²): the load's kinematic acceleration is 4 Ω² q.
    force = np.array([0.0, J2 * 4 * speed ** 2 * q])
    return abs(np.linalg.solve(k - w * w * m + 1j * w * c, force)[1])


@pytest.mark.parametrize('rpm', [900.0, 1500.0, 2400.0])
def test_cli_torsion_matches_two_dof_closed_form(tmp_path, capsys, rpm):
    """Load rx 2X equals the 2-DOF closed form to 0.5 % (O(q) and shaft flexibility: < 0.1 %)."""
    path = tmp_path / 'rig.yaml'
    path.write_text(yaml.safe_dump(TWO_DOF))
    doc = _cli_json(['ujoint', str(path), '--speed', f'{rpm}', '--json',
                     '--output', 'driven@end:rx', '--modes', '8'], capsys)
    ours = _amplitudes(doc)['driven@end:rx'][2.0]
    assert ours == pytest.approx(_torsion_closed_form(rpm / 60 * 2 * math.pi), rel=5e-3)


def test_cli_unbalance_matches_two_dof_closed_form(tmp_path, capsys):
    """--at/--me reach eq. 5's F_imb: the drive disk's y, z 1X is me Ω²/|2k - mΩ² + 2icΩ|."""
    path = tmp_path / 'rig.yaml'
    path.write_text(yaml.safe_dump(TWO_DOF))
    rpm, me = 4000.0, 2e-4
    doc = _cli_json(['ujoint', str(path), '--speed', f'{rpm}', '--json',
                     '--output', 'drive@50 mm:y,drive@50 mm:z',
                     '--at', 'drive@50 mm', '--me', f'{me} kg*m', '--modes', '8'], capsys)
    speed = rpm / 60 * 2 * math.pi
    expected = me * speed ** 2 / abs(2 * KB - M1 * speed ** 2 + 2j * CB * speed)
    amps = _amplitudes(doc)
    for spec in ('drive@50 mm:y', 'drive@50 mm:z'):
        assert amps[spec][1.0] == pytest.approx(expected, rel=2e-3)
    assert doc['unbalance'] == [{'at': 'drive@50 mm', 'me_kg_m': pytest.approx(me),
                                 'phase_deg': 0.0}]


def test_cli_config_unbalance_lists_are_used(tmp_path, capsys):
    """Without --at the sensors' unbalance lists are the F_imb; the sensor then reads 1X."""
    cfg = copy.deepcopy(TWO_DOF)
    cfg['sensors'] = [{'name': 'disk_y', 'at': 'drive@50 mm', 'direction': 'y',
                       'unbalance': [{'at': 'drive@50 mm', 'me': '200 g*mm'}]}]
    path = tmp_path / 'rig.yaml'
    path.write_text(yaml.safe_dump(cfg))
    doc = _cli_json(['ujoint', str(path), '--speed', '4000', '--json', '--modes', '8'],
                    capsys)
    speed = 4000 / 60 * 2 * math.pi
    expected = 2e-4 * speed ** 2 / abs(2 * KB - M1 * speed ** 2 + 2j * CB * speed)
    assert _amplitudes(doc)['disk_y'][1.0] == pytest.approx(expected, rel=2e-3)
