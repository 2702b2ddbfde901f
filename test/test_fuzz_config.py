"""
Property-based fuzzing of unit strings and rig configs (hypothesis).

Every input is either refused with a RotorModelError that names the field
(or file) in a short message, or accepted and physically valid. Profile
``ci`` (conftest: derandomized, 40 examples) runs in CI; ``HYPOTHESIS_PROFILE=long``
is the longer campaign of ``make fuzz``.
"""
import copy
import math
import os
import re

from hypothesis import example, given
from hypothesis import strategies as st
import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.components import part_stiffness_rows
from rotor_model.config import load_config, load_document
from rotor_model.errors import QuantityError, RotorModelError
from rotor_model.ujoint import MAX_MISALIGNMENT
from rotor_model.units import MAGNITUDE_LIMITS, parse_quantity

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RIGS = [os.path.join(ROOT, 'config', f'{n}.yaml')
        for n in ('example_rig', 'secrl_yasa', 'secrl_yasa_short_shaft', 'smearf_4hp')]
TINY = os.path.join(ROOT, 'test', 'data', 'h4_tiny_rig.yaml')
DOCUMENTS = {path: load_document(path) for path in RIGS + [TINY]}
MESSAGE_LIMIT = 2000     # characters of one refusal: short, whatever the input's size

UNIT_WORDS = ['m', 'mm', 'kg', 'g', 's', 'N', 'Pa', 'GPa', 'rad', 'deg', 'rpm', 'Hz', 'lbf',
              'in', 'µm', '%', 'foo', 'e', 'inf', 'nan']
UNIT_PIECES = UNIT_WORDS + ['*', '/', '^', '**', '(', ')', ' ', '2', '-2', '0', '10', '1e3',
                            '.', '+', '-', 'e', '__', '1/', '999999']
TARGETS = sorted(MAGNITUDE_LIMITS) + ['m/N', '', 'm/s^2']


def _quantity_texts():
    number = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                       st.integers(-10**400, 10**400).map(str),
                       st.sampled_from(['', '-', '.', '1e', '1e999', '10**10**10', '0x10']))
    unit = st.lists(st.sampled_from(UNIT_PIECES), max_size=8).map(''.join)
    return st.one_of(st.tuples(number, unit).map(' '.join),
                     st.text(max_size=60),
                     st.text(alphabet='0123456789eE+-.*/^() mkgsNPa', max_size=40))


@pytest.mark.timeout(60)
@given(text=_quantity_texts(), unit=st.sampled_from(TARGETS))
@example(text='10**10**10 m', unit='m')
@example(text='1 m / 0', unit='m')
@example(text='1e+300', unit='Pa')
def test_unit_strings_are_a_bounded_finite_quantity_or_one_line(text, unit):
    try:
        value = parse_quantity(text, unit, 'field.path')
    except QuantityError as err:
        message = str(err)
        assert message.startswith('field.path: ') and '\n' not in message
        assert len(message) < MESSAGE_LIMIT
        return
    assert math.isfinite(value)
    limit = MAGNITUDE_LIMITS.get(unit, (math.inf,))[0]
    assert abs(value) <= limit


# -- config mutations ---------------------------------------------------------------------------
def _leaves(node, path=()):
    """Every (path, value) in a document, containers included."""
    out = [(path, node)] if path else []
    if isinstance(node, dict):
        for key, value in node.items():
            out += _leaves(value, path + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out += _leaves(value, path + (i,))
    return out


PATHS = {rig: [p for p, _ in _leaves(doc)] for rig, doc in DOCUMENTS.items()}
TARGETS_IN_RIGS = [(rig, path) for rig in sorted(PATHS) for path in PATHS[rig]]
EXAMPLE = RIGS[0]
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10**30, 10**30),
    st.booleans(), st.none(),
    st.text(max_size=12),
    st.tuples(st.floats(-1e308, 1e308), st.sampled_from(UNIT_WORDS + ['N/m', 'kg*m^2', 'N*s/m']))
    .map(lambda t: f'{t[0]!r} {t[1]}'),
    st.lists(st.floats(allow_nan=True), max_size=4),
    st.dictionaries(st.sampled_from(['xx', 'yy', 'k', 'name', 'at']), st.floats(), max_size=3),
    st.sampled_from(['-1 N/m', '89.9 deg', '90 deg', '1e6 rad', 'ground', 'nobody', 'a@-1 m',
                     '0', '1e300', '-0', 'true', '10**10**10 m', '1 m / 0']))


FIELD = re.compile(r'[A-Za-z_]+(\[\d+\])+|[A-Za-z_]+\.[A-Za-z_]+')


def _names_field(message, path, structural=False):
    """
    Return whether the refusal names the mutated key or a parent (singular or plural).

    A structural change (an entry deleted, duplicated or retyped) may instead be
    reported where it is referenced (a deleted material, at the section using it),
    so then any field path in the message will do.
    """
    keys = [str(p) for p in path if isinstance(p, str)][-3:]
    forms = keys + [k[:-1] for k in keys if k.endswith('s')] + \
        [k[:-3] + 'y' for k in keys if k.endswith('ies')]
    return any(k in message for k in forms) or (structural and FIELD.search(message))


def _assert_physical(cfg):
    """Assert an accepted config is a rig that can exist: the invariants the validator promises."""
    for path, value in _leaves(cfg.model_dump()):
        if isinstance(value, float) and 'geometry' not in path:   # parts: part_stiffness_rows
            assert math.isfinite(value), path
    for bearing in cfg.bearings:
        k, c = bearing.k, bearing.c
        assert min(k.yy, k.zz, k.xx, k.tilt, k.torsion, c.yy, c.zz, c.xx, c.tilt, c.torsion) >= 0
        assert (0.5 * (c.yz + c.zy)) ** 2 <= c.yy * c.zz * (1 + 1e-6)
        assert 0 < bearing.stiffness_scale < math.inf
    for body in cfg.bodies:
        principal = np.linalg.eigvalsh(body.inertia.tensor())
        assert principal[0] > 0 and principal[2] <= (principal[0] + principal[1]) * (1 + 1e-6)
        assert body.mass > 0
        names = [m.name for m in body.mounts if m.name]
        assert len(names) == len(set(names))
    for coupling in cfg.couplings:
        assert abs(coupling.misalignment_angle) < MAX_MISALIGNMENT
    shafts = {s.name for s in cfg.shafts}
    bodies = {b.name for b in cfg.bodies}
    for sensor in cfg.sensors:
        assert sensor.at in bodies or sensor.at.split('@', 1)[0].strip() in shafts
    for kind in ('shafts', 'bodies', 'disks', 'bearings', 'couplings', 'sensors'):
        names = [item.name for item in getattr(cfg, kind)]
        assert len(names) == len(set(names)), kind
    for material in cfg.materials.values():
        assert 0 < material.E <= 1e13 and 0 < material.G <= 1e13 and material.density > 0
    for shaft in cfg.shafts:
        for section in shaft.sections:
            assert section.length > 0 and isinstance(section.elements, int)
            assert section.elements >= 1 and not isinstance(section.elements, bool)
    assert all(0 < o < math.inf for o in cfg.orders or [])


def _check(document, path, tiny, structural=False):
    try:
        cfg = load_config(document)
        part_stiffness_rows(cfg)    # part geometry is read when its stiffness is derived
    except RotorModelError as err:
        message = str(err)
        assert len(message) < MESSAGE_LIMIT and 'Traceback' not in message
        assert _names_field(message, path, structural), (path, message)
        return
    _assert_physical(cfg)
    if tiny:   # the small rig is cheap to assemble: an accepted config gives finite matrices
        try:
            model = build_model(cfg)
        except RotorModelError:
            return
        for matrix in (model.M, model.K):
            assert np.all(np.isfinite(matrix.data))


@pytest.mark.timeout(120)
@given(target=st.sampled_from(TARGETS_IN_RIGS), value=VALUES)
@example(target=(EXAMPLE, ('bearings', 0, 'k', 'yy')), value=-1e6)
@example(target=(EXAMPLE, ('bodies', 0, 'inertia', 'zz')), value='5 kg*m^2')
@example(target=(EXAMPLE, ('shafts', 0, 'speed_ratio')), value=math.nan)
@example(target=(EXAMPLE, ('shafts', 0, 'sections', 0, 'elements')), value=True)
@example(target=(EXAMPLE, ('sensors', 0, 'at')), value='ground')
@example(target=(EXAMPLE, ('couplings', 0, 'misalignment_angle')), value='89.9 deg')
def test_a_mutated_value_is_refused_by_field_or_physical(target, value):
    rig, path = target
    document = copy.deepcopy(DOCUMENTS[rig])
    node = document
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    _check(document, path, rig == TINY)


@pytest.mark.timeout(120)
@given(data=st.data(), rig=st.sampled_from(sorted(DOCUMENTS)),
       action=st.sampled_from(['delete', 'duplicate', 'wrap', 'empty']))
def test_a_deleted_duplicated_or_retyped_entry_is_refused_or_physical(data, rig, action):
    path = data.draw(st.sampled_from(PATHS[rig]))
    document = copy.deepcopy(DOCUMENTS[rig])
    node = document
    for part in path[:-1]:
        node = node[part]
    key = path[-1]
    if action == 'delete':
        del node[key]
    elif action == 'duplicate' and isinstance(node, list):
        node.append(copy.deepcopy(node[key]))
    elif action == 'duplicate':
        node[f'{key}_copy'] = copy.deepcopy(node[key])
    elif action == 'wrap':
        node[key] = [node[key]]
    else:
        node[key] = type(node[key])() if isinstance(node[key], (dict, list, str)) else {}
    _check(document, path, rig == TINY, structural=True)


@pytest.fixture(scope='module')
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp('fuzz_config')


@pytest.mark.slow
@pytest.mark.timeout(120)
@given(rig=st.sampled_from(sorted(DOCUMENTS)), data=st.data(),
       action=st.sampled_from(['truncate', 'flip', 'insert', 'duplicate_line', 'nest']))
def test_damaged_yaml_text_is_refused_naming_the_file_or_physical(folder, rig, data, action):
    raw = open(rig, 'rb').read()
    at = data.draw(st.integers(0, len(raw) - 1))
    if action == 'truncate':
        raw = raw[:at]
    elif action == 'flip':
        raw = raw[:at] + bytes([raw[at] ^ data.draw(st.integers(1, 255))]) + raw[at + 1:]
    elif action == 'insert':
        raw = raw[:at] + data.draw(st.binary(min_size=1, max_size=8)) + raw[at:]
    elif action == 'duplicate_line':
        lines = raw.splitlines(keepends=True)
        i = at % len(lines)
        raw = b''.join(lines[:i + 1] + lines[i:])
    else:
        depth = data.draw(st.sampled_from([50, 1000, 10000]))
        raw = raw + b'extra: ' + b'[' * depth + b']' * depth + b'\n'
    path = folder / f'{action}.yaml'
    path.write_bytes(raw)
    try:
        cfg = load_config(str(path))
    except RotorModelError as err:
        message = str(err)
        assert message.startswith(str(path)) and len(message) < MESSAGE_LIMIT
        return
    _assert_physical(cfg)
