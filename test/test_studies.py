"""
Parameter paths, sweeps, analytic eigenvalue sensitivities, calibration, mode-shape data.

Sensitivities are checked against central finite differences of the
eigenvalues; the rigid block on mounts against the closed form f ∝ √k; the
mode-shape curves against the pinned-pinned sine; calibration by recovering
known stiffness scales from frequencies the model produced with them.
"""
import json
import math
import pathlib

import numpy as np
import pytest
from rotor_model import studies
from rotor_model.cli import main
from rotor_model.errors import RotorModelError
from rotor_model.modal import mac, modes
from rotor_model.shape_plot import shape_lines
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMEARF = ROOT / 'config' / 'smearf_4hp.yaml'


def toy_rig():
    """Shaft + disk on anisotropic damped bearings, a coupling, and a block on mounts."""
    return {
        'rig': 'toy',
        'materials': {'steel': {'E': 2.05e11, 'G': 7.9e10, 'density': 7850,
                                'internal_damping': 2e-5}},
        'shafts': [
            {'name': 'a', 'material': 'steel',
             'sections': [{'length': '800 mm', 'outer_diameter': '40 mm', 'elements': 6}]},
            {'name': 'b', 'material': 'steel',
             'sections': [{'length': '200 mm', 'outer_diameter': '30 mm', 'elements': 2}]}],
        'disks': [{'name': 'disk', 'at': 'a@300 mm', 'mass': '6 kg', 'polar_inertia': 0.05,
                   'diametral_inertia': 0.03}],
        'bearings': [
            {'name': 'b1', 'at': 'a@0 mm', 'k': {'yy': 2e7, 'zz': 3e7, 'xx': 1e8},
             'c': {'yy': 300, 'zz': 300}},
            {'name': 'b2', 'at': 'a@end', 'k': {'yy': 1.5e7, 'zz': 2.5e7},
             'c': {'yy': 300, 'zz': 300}},
            {'name': 'b3', 'at': 'b@100 mm', 'to': 'block', 'k': {'yy': 5e7, 'zz': 5e7}}],
        'couplings': [{'name': 'c1', 'between': ['a@end', 'b@start'],
                       'stiffness': {'torsional': 2e4, 'radial': 2e6, 'angular': 3e3,
                                     'axial': 1e7}}],
        'bodies': [{'name': 'block', 'mass': 20, 'center_of_gravity': [1.0, 0.0, 0.05],
                    'inertia': {'xx': 0.3, 'yy': 0.4, 'zz': 0.35},
                    'mounts': [{'name': f'm{i}', 'at': [1.0 + dx, dy, -0.05],
                                'stiffness': {'x': 3e5, 'y': 3e5, 'z': 6e5}}
                               for i, (dx, dy) in enumerate(
                                   [(-0.1, 0.1), (-0.1, -0.1), (0.1, 0.1), (0.1, -0.1)])]}],
    }


def block_only():
    """Return a rigid block on four identical mounts: every frequency scales with √k."""
    doc = toy_rig()
    return {'rig': 'block', 'bodies': doc['bodies']}


def test_parameter_paths():
    """Names pick list entries, other steps apply to every entry, stiffness_scale defaults to 1."""
    doc = toy_rig()
    assert studies.get_parameter(doc, 'bodies.block.mounts.stiffness_scale') == 1.0
    updated = studies.set_parameter(doc, 'bodies.block.mounts.stiffness_scale', 2.5)
    assert [m['stiffness_scale'] for m in updated['bodies'][0]['mounts']] == [2.5] * 4
    assert 'stiffness_scale' not in doc['bodies'][0]['mounts'][0]
    assert studies.get_parameter(doc, 'disks.disk.mass') == pytest.approx(6.0)
    assert studies.get_parameter(doc, 'shafts.a.sections.0.outer_diameter') == pytest.approx(0.04)
    one = studies.set_parameter(doc, 'bodies.block.mounts.m2.stiffness.z', 1e6)
    with pytest.raises(RotorModelError, match='different values'):
        studies.get_parameter(one, 'bodies.block.mounts.stiffness.z')
    with pytest.raises(RotorModelError, match=r"'bearings.b7.k.yy'.*no field 'b7'|b7"):
        studies.get_parameter(doc, 'bearings.b7.k.yy')
    with pytest.raises(RotorModelError, match="no field 'qq'"):
        studies.get_parameter(doc, 'couplings.c1.stiffness.qq')


def test_block_sweep_follows_square_root_law():
    """Scaling all mounts by s scales every rigid-block frequency by √s; sensitivity 1/2."""
    doc = block_only()
    result = studies.sweep(doc, 'bodies.block.mounts.stiffness_scale', [0.5, 1.0, 2.0], count=6)
    ratio = result.frequency_hz[2] / result.frequency_hz[0]
    np.testing.assert_allclose(ratio, 2.0, rtol=1e-8)
    assert np.all(result.sensitive())
    _, table = studies.sensitivities(doc, ['bodies.block.mounts.stiffness_scale'], count=6)
    for s in table['bodies.block.mounts.stiffness_scale']:
        assert s.normalised == pytest.approx(0.5, abs=1e-6)


@pytest.mark.parametrize('path', ['bearings.b1.stiffness_scale', 'disks.disk.mass',
                                  'bodies.block.mounts.stiffness_scale',
                                  'couplings.c1.stiffness.angular'])
def test_sensitivities_match_finite_differences(path):
    """Analytic dλ/dp (left/right eigenvectors) equals the central difference of λ(p)."""
    doc = toy_rig()
    speed = 400.0
    found, table = studies.sensitivities(doc, [path], speed=speed, count=8)
    value = studies.get_parameter(doc, path)
    h = 1e-4 * value
    plus = modes(studies.build(studies.set_parameter(doc, path, value + h)), speed, 14)
    minus = modes(studies.build(studies.set_parameter(doc, path, value - h)), speed, 14)
    for mode, s in zip(found, table[path]):
        def follow(candidates):
            score = [mac(mode.shape[:, None], c.shape[:, None])[0, 0]
                     - abs(c.eigenvalue - mode.eigenvalue) / abs(mode.eigenvalue)
                     for c in candidates]
            return candidates[int(np.argmax(score))].eigenvalue
        fd = (follow(plus) - follow(minus)) / (2.0 * h)
        scale = abs(mode.eigenvalue) / value
        assert abs(s.eigenvalue_derivative - fd) < 1e-4 * scale + 1e-6 * abs(fd), \
            (mode.frequency_hz, s.eigenvalue_derivative, fd)


def test_pinned_pinned_shape_is_a_sine():
    """The first bending mode of a shaft on rigid end supports plots as sin(πx/L)."""
    doc = {'rig': 'beam', 'materials': toy_rig()['materials'],
           'shafts': [{'name': 's', 'material': 'steel',
                       'sections': [{'length': 1.0, 'outer_diameter': 0.03, 'elements': 16}]}],
           'bearings': [{'name': f'e{i}', 'at': at,
                         'k': {'yy': 1e12, 'zz': 1e12, 'xx': 1e12, 'torsion': 1e9}}
                        for i, at in enumerate(['s@start', 's@end'])]}
    model = studies.build(doc)
    first = [m for m in modes(model, 0.0, 4) if not m.is_rigid][0]
    x = shape_lines(model, first)['shafts']['s']['x']
    # The orbit radius √(|v|² + |w|²) is the same for any basis of the y/z pair.
    n = model.n_shaft_nodes
    radius = np.hypot(np.abs(first.shape[0:6 * n:6]), np.abs(first.shape[2:6 * n:6]))
    np.testing.assert_allclose(radius / radius.max(), np.sin(np.pi * x), atol=2e-3)


@pytest.mark.slow
def test_calibration_recovers_known_stiffness_scales():
    """Frequencies from perturbed mounts and flex disk c6 give those scales back."""
    doc = studies.load_document(SMEARF)
    mounts, c6 = 'bodies.engine_block.mounts.stiffness_scale', 'couplings.c6.stiffness_scale'
    truth = studies.set_parameter(studies.set_parameter(doc, mounts, 1.35), c6, 0.8)
    predicted = [m for m in modes(studies.build(truth), 0.0, 14) if not m.is_rigid]

    def offset(mode):
        return min(abs(mode.frequency_hz - f) / f for f in (50, 130, 240))
    # the pitch mode and both members of the y/z pairs near 130 and 240 Hz
    picks = sorted(predicted, key=offset)[:5]
    measured = [studies.MeasuredMode(m.frequency_hz, m.family) for m in picks]
    result = studies.calibrate(doc, measured, [mounts, c6], [(0.2, 5.0), (0.2, 5.0)])
    assert result.after[mounts] == pytest.approx(1.35, rel=1e-5)
    assert result.after[c6] == pytest.approx(0.8, rel=1e-5)
    assert max(abs(r['after_error_pct']) for r in result.rows) < 1e-4
    assert max(abs(r['before_error_pct']) for r in result.rows) > 3.0


@pytest.mark.slow
def test_cli_sweep_shapes_calibrate(tmp_path, capsys):
    """The three subcommands run on a config file and honour their output contracts."""
    config = tmp_path / 'toy.yaml'
    config.write_text(yaml.safe_dump(toy_rig()))
    assert main(['sweep', str(config), '--param', 'bearings.b1.stiffness_scale',
                 '--values', '0.5:2:3', '--spacing', 'log', '--json',
                 '--plot', str(tmp_path / 'sweep.png')]) == 0
    document = json.loads(capsys.readouterr().out)
    assert document['values'] == pytest.approx([0.5, 1.0, 2.0])
    assert len(document['modes'][0]['frequency_hz']) == 3
    assert (tmp_path / 'sweep.png').stat().st_size > 10_000
    assert main(['shapes', str(config), '--count', '3', '--json',
                 '--plot', str(tmp_path / 'shapes.png')]) == 0
    shapes = json.loads(capsys.readouterr().out)
    assert len(shapes['modes']) == 3
    assert shapes['modes'][0]['frequency_rpm'] == pytest.approx(
        60 * shapes['modes'][0]['frequency_hz'])
    assert (tmp_path / 'shapes.png').stat().st_size > 10_000
    truth = studies.set_parameter(toy_rig(), 'bodies.block.mounts.stiffness_scale', 1.6)
    target = [m for m in modes(studies.build(truth), 0.0, 6) if not m.is_rigid][:3]
    measured = tmp_path / 'measured.yaml'
    measured.write_text(yaml.safe_dump(
        {'speed_rpm': 0.0, 'measured': [{'frequency_hz': float(m.frequency_hz)}
                                        for m in target]}))
    out = tmp_path / 'calibrated.yaml'
    assert main(['calibrate', str(config), '--measured', str(measured), '--params',
                 'bodies.block.mounts.stiffness_scale', '--bounds', '0.2:5',
                 '--output', str(out), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['params'][0]['after'] == pytest.approx(1.6, rel=1e-3)
    written = studies.load_document(out)
    assert studies.get_parameter(written, 'bodies.block.mounts.stiffness_scale') == \
        pytest.approx(1.6, rel=1e-3)


def test_cli_errors_name_the_parameter(tmp_path, capsys):
    """A bad parameter path is a one-line error naming it, exit status 2."""
    config = tmp_path / 'toy.yaml'
    config.write_text(yaml.safe_dump(toy_rig()))
    assert main(['sweep', str(config), '--param', 'bearings.b9.stiffness_scale',
                 '--values', '1,2']) == 2
    assert 'bearings.b9.stiffness_scale' in capsys.readouterr().err
    measured = tmp_path / 'm.yaml'
    measured.write_text('measured: [{frequency_hz: -3}]\n')
    assert main(['calibrate', str(config), '--measured', str(measured), '--params',
                 'bearings.b1.stiffness_scale']) == 2
    assert 'frequency_hz' in capsys.readouterr().err
    assert math.isfinite(studies.get_parameter(toy_rig(), 'bearings.b1.k.yy'))


def _fake(frequency, family, body=0.0):
    from rotor_model.results import Mode
    energy = dict.fromkeys(studies.ENERGY_FAMILIES, 0.0)
    energy[family] = 1.0 - body
    energy['body'] += body
    return Mode(0, complex(0, 2 * math.pi * frequency), frequency, 0.0, 0.0, 'none', family,
                False, np.zeros(1), energy)


def test_pairing_uses_family_and_common_factor():
    """Family decides between two close modes; a common 25 % offset still pairs in order."""
    predicted = [_fake(48.0, 'lateral'), _fake(52.0, 'body', body=0.9), _fake(130.0, 'lateral')]
    pairs = studies.pair_modes([studies.MeasuredMode(49.0, 'body'),
                                studies.MeasuredMode(128.0, 'lateral')], predicted)
    assert [p.frequency_hz for p in pairs] == [52.0, 130.0]
    predicted = [_fake(f, 'body') for f in (28.2, 30.3, 42.9, 55.1)]
    measured = [studies.MeasuredMode(f) for f in (35.3, 37.9, 53.6)]
    assert [p.frequency_hz for p in studies.pair_modes(measured, predicted)] == [28.2, 30.3, 42.9]
