"""
Sweeps over parameters that change the mesh, parameters that move together, sweep overlays.

A shaft-length sweep with a fixed sensor station changes the node count
between values (the station falls on an element edge at some lengths), so
modes must be tracked on shapes at common stations. The rig is a uniform
shaft pinned at both ends and held in torsion at its start, so its third
lateral pair (f ∝ 1/L²) and its first torsional mode (f = c/4L) cross inside
the sweep: each track is checked against its exact continuum solution at
every length (Rayleigh beam, with rotary inertia), and must keep its family
through the crossing.
"""
import json
import math

import numpy as np
import pytest
from rotor_model import studies
from rotor_model.cli import main
from rotor_model.errors import RotorModelError
import yaml

E, G, RHO = 2.05e11, 7.9e10, 7850.0
D = 0.04
LENGTHS = [0.7, 0.8, 0.9, 1.0, 1.2, 1.4]


def pinned_shaft(length=1.0):
    """Uniform shaft pinned at both ends, torsion fixed at the start, free at the end."""
    return {
        'rig': 'pinned shaft with an end disk',
        'materials': {'steel': {'E': E, 'G': G, 'density': RHO}},
        'shafts': [{'name': 'a', 'material': 'steel',
                    'sections': [{'length': length, 'outer_diameter': D, 'elements': 12}]}],
        'bearings': [{'name': 'b1', 'at': 'a@start',
                      'k': {'yy': 1e10, 'zz': 1e10, 'xx': 1e10, 'torsion': 1e9}},
                     {'name': 'b2', 'at': 'a@end', 'k': {'yy': 1e10, 'zz': 1e10}}],
        # A fixed station: on an element edge at L = 0.7 m (6 L/12), between edges elsewhere.
        'sensors': [{'name': 'probe', 'at': 'a@350 mm', 'direction': 'y'}],
    }


def pinned_lateral_hz(length, n=1):
    """n-th bending frequency of a pinned-pinned Rayleigh shaft (Hz), rotary inertia included."""
    area, inertia = math.pi * D ** 2 / 4, math.pi * D ** 4 / 64
    k = n * math.pi / length
    return k * k * math.sqrt(E * inertia / (RHO * area)) / math.sqrt(
        1 + k * k * inertia / area) / (2 * math.pi)


def torsion_hz(length):
    """First torsional frequency of a fixed-free uniform shaft, c / 4L (Hz)."""
    return math.sqrt(G / RHO) / (4 * length)


def test_length_sweep_changes_the_mesh_and_tracks_through_a_crossing():
    """Tracks at common stations follow the exact lateral and torsional solutions at every L."""
    doc = pinned_shaft()
    ndof = {studies.build(studies.set_parameter(doc, 'shafts.a.sections.0.length', v)).ndof
            for v in LENGTHS}
    assert len(ndof) > 1, 'the sweep must change the DOF count to test tracking'
    result = studies.sweep(doc, 'shafts.a.sections.0.length', LENGTHS, count=7)
    assert result.common_stations
    families = [[m.family for m in row] for row in result.tracked]
    torsional = [j for j in range(7) if all(f[j] == 'torsional' for f in families)]
    lateral = [j for j in range(7) if all(f[j] == 'lateral' for f in families)]
    assert len(torsional) == 1 and len(lateral) == 6, families
    exact_t = np.array([torsion_hz(v) for v in LENGTHS])
    np.testing.assert_allclose(result.frequency_hz[:, torsional[0]], exact_t, rtol=5e-3)
    orders = []
    for j in lateral:
        first = result.frequency_hz[0, j]
        n = min((1, 2, 3), key=lambda k: abs(pinned_lateral_hz(LENGTHS[0], k) - first))
        orders.append(n)
        np.testing.assert_allclose(result.frequency_hz[:, j],
                                   [pinned_lateral_hz(v, n) for v in LENGTHS], rtol=5e-3)
    assert sorted(orders) == [1, 1, 2, 2, 3, 3]
    # The third lateral pair starts above the torsional mode and ends below it: a crossing.
    third = np.array([pinned_lateral_hz(v, 3) for v in LENGTHS])
    assert third[0] > exact_t[0] and third[-1] < exact_t[-1]


def test_common_station_shapes_agree_between_meshes():
    """The same mode on two meshes of one shaft has MAC ~1 at common stations, ~0 across modes."""
    coarse = studies.build(pinned_shaft())
    fine = studies.build(studies.set_parameter(pinned_shaft(), 'shafts.a.sections.0.elements',
                                               20))
    assert coarse.ndof != fine.ndof
    from rotor_model.modal import mac, modes
    grid = studies.station_grid(coarse)
    a = next(m for m in modes(coarse, 0.0, 10) if m.family == 'torsional')
    b = next(m for m in modes(fine, 0.0, 10) if m.family == 'torsional')
    lat = next(m for m in modes(fine, 0.0, 10) if m.family == 'lateral')
    sa = studies.station_shapes(coarse, a.shape, grid)
    sb = studies.station_shapes(fine, np.column_stack([b.shape, lat.shape]), grid)
    values = mac(sa, sb)[0]
    assert values[0] > 0.999
    assert values[1] < 1e-6


def block_rig():
    """Return a rigid block on four identical mounts: every frequency scales with √k."""
    return {'rig': 'block', 'bodies': [{
        'name': 'block', 'mass': 20, 'center_of_gravity': [1.0, 0.0, 0.05],
        'inertia': {'xx': 0.3, 'yy': 0.4, 'zz': 0.35},
        'mounts': [{'name': f'm{i}', 'at': [1.0 + dx, dy, -0.05],
                    'stiffness': {'x': 3e5, 'y': 3e5, 'z': 6e5}}
                   for i, (dx, dy) in enumerate([(-0.1, 0.1), (-0.1, -0.1), (0.1, 0.1),
                                                 (0.1, -0.1)])]}]}


def test_paths_move_together_as_a_list_or_a_pattern():
    """A brace pattern and a comma list address the same entries; only those move."""
    doc = block_rig()
    pattern = 'bodies.block.mounts.{m0,m3}.stiffness_scale'
    listed = 'bodies.block.mounts.m0.stiffness_scale, bodies.block.mounts.m3.stiffness_scale'
    assert studies.expand_parameter(pattern) == studies.expand_parameter(listed) == [
        'bodies.block.mounts.m0.stiffness_scale', 'bodies.block.mounts.m3.stiffness_scale']
    updated = studies.set_parameter(doc, pattern, 2.0)
    assert [m.get('stiffness_scale', 1.0) for m in updated['bodies'][0]['mounts']] == \
        [2.0, 1.0, 1.0, 2.0]
    assert studies.get_parameter(updated, listed) == 2.0
    with pytest.raises(RotorModelError, match='different values'):
        studies.get_parameter(updated, 'bodies.block.mounts.{m0,m1}.stiffness_scale')
    with pytest.raises(RotorModelError, match='unbalanced braces'):
        studies.expand_parameter('bodies.block.mounts.{m0,m1.stiffness_scale')
    with pytest.raises(RotorModelError, match="'m7'"):
        studies.get_parameter(doc, 'bodies.block.mounts.{m0,m7}.stiffness_scale')
    # All four mounts through a pattern: every block frequency follows √s exactly.
    every = 'bodies.block.mounts.{m0,m1,m2,m3}.stiffness_scale'
    result = studies.sweep(doc, every, [0.5, 2.0], count=6)
    np.testing.assert_allclose(result.frequency_hz[1] / result.frequency_hz[0], 2.0, rtol=1e-8)
    _, table = studies.sensitivities(doc, [every], count=6)
    for s in table[every]:
        assert s.normalised == pytest.approx(0.5, abs=1e-6)


@pytest.mark.slow
def test_cli_sweep_numbers_from_one_and_overlays(tmp_path, capsys):
    """Modes from 1 in text and JSON; FRF overlay peaks sit on the tracked frequencies."""
    config = tmp_path / 'shaft.yaml'
    config.write_text(yaml.safe_dump(pinned_shaft()))
    frf_png, shapes_png = tmp_path / 'frf.png', tmp_path / 'shapes.png'
    assert main(['sweep', str(config), '--param', 'shafts.a.sections.0.length',
                 '--values', '0.7,0.8,1.0', '--count', '3', '--quiet',
                 '--frf-plot', str(frf_png), '--input', 'a@200 mm:y', '--output', 'probe',
                 '--freqs', '20:250:800', '--shapes-plot', str(shapes_png),
                 '--shape-mode', '1']) == 0
    out = capsys.readouterr().out
    assert 'common stations' in out
    table = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert table[0][0] == '1' and not any(row[0] == '0' for row in table)
    assert frf_png.stat().st_size > 10_000 and shapes_png.stat().st_size > 10_000
    assert main(['sweep', str(config), '--param', 'shafts.a.sections.0.length',
                 '--values', '0.7,0.8,1.0', '--count', '3', '--json']) == 0
    document = json.loads(capsys.readouterr().out)
    assert [m['mode'] for m in document['modes']] == [1, 2, 3]
    assert [s['mode'] for s in document['sensitivity']] == [1, 2, 3]
    assert document['tracking'] == 'common stations'
    from rotor_model.commands.sweep import sweep_frfs
    from rotor_model.forced import pick_peaks
    freq = np.linspace(20.0, 250.0, 2300)
    result = studies.sweep(pinned_shaft(), 'shafts.a.sections.0.length', [0.7, 1.0], count=3,
                           stations=['a@200 mm'])
    for h, row in zip(sweep_frfs(result, 'a@200 mm:y', 'probe', freq), result.tracked):
        peaks, _ = pick_peaks(freq, h)
        lateral = [m.frequency_hz for m in row if m.family == 'lateral']
        assert min(abs(p - lateral[0]) for p in peaks) < 0.5
    assert main(['sweep', str(config), '--param', 'shafts.a.sections.0.length',
                 '--values', '0.7,0.8', '--count', '3', '--shapes-plot', str(shapes_png),
                 '--shape-mode', '9']) == 2
    assert '--shape-mode' in capsys.readouterr().err
