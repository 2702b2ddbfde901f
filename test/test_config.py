"""Rig config contract: units, validation errors with paths, stations."""
import math

import pytest
from rotor_model.config import load_config, station_of
from rotor_model.errors import RotorModelError
from rotor_model.units import parse_quantity


def _rig(**changes):
    doc = {
        'rig': 'test',
        'materials': {'steel': {'E': '205 GPa', 'G': '79 GPa', 'density': '7850 kg/m^3'}},
        'shafts': [{'name': 'a', 'material': 'steel',
                    'sections': [{'length': '1 m', 'outer_diameter': '50 mm', 'elements': 4}]}],
    }
    doc.update(changes)
    return doc


@pytest.mark.parametrize('text, unit, expected', [
    ('120 mm', 'm', 0.12), ('6000 rpm', 'rad/s', 6000 * math.pi / 30), ('3 deg', 'rad',
                                                                        math.radians(3)),
    ('2e8 N/m', 'N/m', 2e8), ('7850 kg/m^3', 'kg/m^3', 7850.0), ('5e3 N*m/rad', 'N*m/rad', 5e3),
    (15, 'm', 15.0), ('205 GPa', 'Pa', 205e9), ('1 lbf/in', 'N/m', 175.126835),
])
def test_parse_quantity_converts_to_si(text, unit, expected):
    assert parse_quantity(text, unit, 'f') == pytest.approx(expected, rel=1e-6)


def test_wrong_dimension_names_the_path_and_value():
    doc = _rig()
    doc['shafts'][0]['sections'][0]['outer_diameter'] = '50 kg'
    with pytest.raises(RotorModelError) as err:
        load_config(doc)
    text = str(err.value)
    assert 'shafts[0].sections[0].outer_diameter' in text
    assert "'50 kg'" in text and ' m ' in text


def test_every_problem_is_listed_once():
    doc = _rig(operating_range={'min': '6000 rpm', 'max': '1000 rpm'})
    doc['shafts'][0]['sections'][0]['inner_diameter'] = '60 mm'
    with pytest.raises(RotorModelError) as err:
        load_config(doc)
    text = str(err.value)
    assert 'inner_diameter' in text and 'operating_range' in text


def test_unknown_keys_and_materials_are_rejected():
    with pytest.raises(RotorModelError, match='outer_diamter'):
        doc = _rig()
        doc['shafts'][0]['sections'][0]['outer_diamter'] = '5 mm'
        load_config(doc)
    with pytest.raises(RotorModelError, match="material 'brass' is not defined"):
        doc = _rig()
        doc['shafts'][0]['material'] = 'brass'
        load_config(doc)


def test_bearing_target_must_be_ground_or_a_body():
    doc = _rig(bearings=[{'name': 'b', 'at': 'a@0', 'to': 'engine', 'k': {'yy': 1e6}}])
    with pytest.raises(RotorModelError, match=r'bearings\[0\]\.to'):
        load_config(doc)


def test_yaml_file_errors_name_the_file(tmp_path):
    path = tmp_path / 'rig.yaml'
    path.write_text('rig: [unclosed\n')
    with pytest.raises(RotorModelError, match='rig.yaml: not valid YAML'):
        load_config(str(path))
    with pytest.raises(RotorModelError, match='cannot read'):
        load_config(str(tmp_path / 'missing.yaml'))


def test_station_parsing():
    assert station_of('xhd@120 mm', 'p') == ('xhd', pytest.approx(0.12))
    assert station_of('xhd@end', 'p') == ('xhd', 'end')
    with pytest.raises(RotorModelError, match='shaft@position'):
        station_of('xhd', 'disks[0].at')


def test_default_orders_follow_the_engine():
    cfg = load_config(_rig(engine={'cylinders': 1, 'strokes': 4}))
    assert cfg.analysis_orders == [0.5, 1.0, 1.5, 2.0]
    cfg = load_config(_rig(engine={'cylinders': 4, 'strokes': 4}))
    assert cfg.analysis_orders == [1.0, 2.0, 4.0, 6.0, 8.0]
    cfg = load_config(_rig(orders=[1, 3]))
    assert cfg.analysis_orders == [1.0, 3.0]
