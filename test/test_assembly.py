"""Assembly: DOF naming, station splitting, symmetry, speed ratios, body links."""
import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.config import load_config
from rotor_model.elements import rigid_point_map
from rotor_model.errors import RotorModelError

STEEL = {'E': 2.05e11, 'G': 7.9e10, 'density': 7850.0, 'internal_damping': 1e-4}


def _two_shafts(ratio=2.0):
    return load_config({
        'materials': {'steel': STEEL},
        'shafts': [
            {'name': 'a', 'material': 'steel',
             'sections': [{'length': 0.4, 'outer_diameter': 0.04, 'elements': 4}]},
            {'name': 'b', 'material': 'steel', 'speed_ratio': ratio,
             'sections': [{'length': 0.3, 'outer_diameter': 0.03, 'elements': 3}]}],
        'disks': [{'name': 'd', 'at': 'a@0.13', 'mass': 5.0, 'polar_inertia': 0.02}],
        'bearings': [{'name': 'b1', 'at': 'a@start', 'k': {'yy': 1e7, 'zz': 1e7}},
                     {'name': 'b2', 'at': 'b@end', 'k': {'yy': 1e7, 'zz': 1e7}}],
        'couplings': [{'name': 'c', 'between': ['a@end', 'b@start'],
                       'stiffness': {'torsional': 1e3, 'radial': 1e6, 'angular': 1e3,
                                     'axial': 1e6}}],
        'sensors': [{'name': 's', 'at': 'b@0.21', 'direction': 'z'}],
    })


def test_stations_split_elements_and_every_dof_is_named():
    model = build_model(_two_shafts())
    # shaft a: 5 section nodes + the disk station; b: 4 nodes + the sensor station
    assert model.n_shaft_nodes == 11
    assert model.ndof == 66 == len(set(model.dofs.names))
    assert model.dofs.names[model.dof('a@0.13', 'y')] == 'a@0.13:y'
    assert model.sensor_dof('s') == model.dofs.index('b@0.21:z')
    assert model.node_x[model.node_of('b@start')] == pytest.approx(0.4)


def test_matrices_are_symmetric_and_gyroscopics_skew():
    model = build_model(_two_shafts())
    for m in (model.M, model.K, model.C):
        assert abs(m - m.T).max() < 1e-9 * abs(m).max()
    assert abs(model.G + model.G.T).max() < 1e-15
    assert abs(model.Krd + model.Krd.T).max() < 1e-9 * abs(model.Krd).max()
    mass = 7850 * np.pi / 4 * (0.04**2 * 0.4 + 0.03**2 * 0.3) + 5.0
    assert model.total_mass() == pytest.approx(mass, rel=1e-12)


def test_speed_ratio_scales_each_shafts_gyroscopics():
    one = build_model(_two_shafts(1.0))
    two = build_model(_two_shafts(2.0))
    b_dofs = [i for i, n in enumerate(one.dofs.names) if n.startswith('b@0.1:')]
    g1 = one.G[b_dofs][:, b_dofs].toarray()
    g2 = two.G[b_dofs][:, b_dofs].toarray()
    assert np.abs(g1).max() > 0
    np.testing.assert_allclose(g2, 2.0 * g1)
    _, c, k = two.system(100.0)
    np.testing.assert_allclose((c - two.C).toarray(), 100.0 * two.G.toarray())
    np.testing.assert_allclose((k - two.K).toarray(), 100.0 * two.Krd.toarray())


def test_station_beyond_the_shaft_is_an_error():
    cfg = _two_shafts()
    cfg.disks[0].at = 'a@0.5'
    with pytest.raises(RotorModelError, match=r"disks\[0\]\.at.*beyond the end of shaft 'a'"):
        build_model(cfg)


def test_rigid_point_map_is_a_small_rotation():
    t = rigid_point_map(np.array([0.1, 0.2, 0.3]))
    q = np.zeros(6)
    q[5] = 1e-3      # rotation about x moves a point at (y, z) = (0.2, 0.3) by (-0.3, 0.2) mrad
    p = t @ q
    assert p[0] == pytest.approx(-0.3e-3) and p[2] == pytest.approx(0.2e-3) and p[4] == 0


def test_shaft_bearing_to_body_couples_node_and_body():
    cfg = load_config({
        'materials': {'steel': STEEL},
        'shafts': [{'name': 'a', 'material': 'steel',
                    'sections': [{'length': 0.2, 'outer_diameter': 0.04, 'elements': 2}]}],
        'bearings': [{'name': 'm', 'at': 'a@0.1', 'to': 'blk', 'k': {'yy': 1e6}}],
        'bodies': [{'name': 'blk', 'mass': 10, 'center_of_gravity': [0.1, 0, 0.2],
                    'inertia': {'xx': 1, 'yy': 1, 'zz': 1},
                    'mounts': [{'at': [0.1, 0, 0], 'stiffness': {'y': 1e5}}]}],
    })
    model = build_model(cfg)
    k = model.K.toarray()
    node_y = model.dof('a@0.1', 'y')
    body_y, body_rx = model.dof('blk', 'y'), model.dof('blk', 'rx')
    assert k[node_y, body_y] == pytest.approx(-1e6)
    # the shaft sits 0.2 m below the CG: a roll of the block moves it along +y
    assert k[node_y, body_rx] == pytest.approx(-1e6 * 0.2)
