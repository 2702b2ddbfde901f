"""
The report's rigs as shipped configs (section 3).

SmEARF / 4 hp at 0 rpm: first mode near 50 Hz dominated by engine-block
pitch, shaft modes near 130 and 240 Hz with little block motion; the pitch
mode moves with the mount stiffness and the shaft modes do not (figs. 16-17).
SECRL: the long multilayer shaft's lateral modes split into forward/backward
whirl and cross the order lines inside the operating range; the short shaft
moves them out (fig. 22 discussion).
"""
import pathlib

import numpy as np
import pytest
from rotor_model import components, studies
from rotor_model.campbell import campbell
from rotor_model.config import DIRECTIONS, load_config
from rotor_model.modal import modes

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMEARF = ROOT / 'config' / 'smearf_4hp.yaml'
SECRL = ROOT / 'config' / 'secrl_yasa.yaml'
SECRL_SHORT = ROOT / 'config' / 'secrl_yasa_short_shaft.yaml'
MOUNTS = 'bodies.engine_block.mounts.stiffness_scale'


@pytest.fixture(scope='module')
def smearf():
    """Return the SmEARF document, model and elastic modes at 0 rpm."""
    document = studies.load_document(SMEARF)
    model = studies.build(document)
    found = [m for m in modes(model, 0.0, 16) if not m.is_rigid]
    return document, model, found


def _nearest(found, frequency_hz, family=None):
    pool = [m for m in found if family is None or m.family == family]
    return min(pool, key=lambda m: abs(m.frequency_hz - frequency_hz))


def _block_kinetic(model, mode):
    """Kinetic energy share of each engine-block DOF direction (dict)."""
    shape = mode.shape
    kinetic = np.real(np.conj(shape) * (model.M @ shape))
    base = model.dofs.index('engine_block:y')
    return dict(zip(DIRECTIONS, kinetic[base:base + 6] / kinetic.sum()))


def test_smearf_first_mode_is_block_pitch_near_50_hz(smearf):
    """Lowest elastic mode: within 10 % of 50 Hz, engine block, rotation mainly pitch (about y)."""
    _, model, found = smearf
    first = found[0]
    assert first.frequency_hz == pytest.approx(50.0, rel=0.10)
    assert first.family == 'body' and first.energy['body'] > 0.8
    block = _block_kinetic(model, first)
    assert block['ry'] > 5.0 * max(block['rx'], block['rz'])
    assert block['y'] < 0.05


@pytest.mark.parametrize('target', [130.0, 240.0])
def test_smearf_shaft_modes_near_130_and_240_hz(smearf, target):
    """Lateral shaft modes within 10 % of 130 and 240 Hz with little block motion."""
    _, _, found = smearf
    mode = _nearest(found, target, 'lateral')
    assert mode.frequency_hz == pytest.approx(target, rel=0.10)
    assert mode.energy['body'] < 0.05


def test_smearf_mount_stiffness_moves_only_the_block_mode(smearf):
    """Figs. 16-17: the pitch mode rises with mount stiffness, the shaft modes do not."""
    document, model, found = smearf
    picks = [found[0], _nearest(found, 130.0, 'lateral'), _nearest(found, 240.0, 'lateral')]
    _, table = studies.sensitivities(document, [MOUNTS, 'couplings.c6.stiffness_scale'],
                                     model=model, found=picks)
    pitch, shaft_130, shaft_240 = table[MOUNTS]
    assert 0.2 < pitch.normalised < 0.5
    assert abs(shaft_130.normalised) < 0.01 and abs(shaft_240.normalised) < 0.01
    coupling = table['couplings.c6.stiffness_scale']
    assert coupling[1].normalised > 0.1 and coupling[2].normalised > 0.1
    sweep = studies.sweep(document, MOUNTS, [0.5, 1.0, 2.0], count=12)
    sensitive = dict(zip(np.round(sweep.frequency_hz[1]), sweep.sensitive()))
    assert sensitive[round(found[0].frequency_hz)]
    assert not sensitive[round(picks[1].frequency_hz)]
    assert sweep.frequency_hz[2, 0] / sweep.frequency_hz[0, 0] > 1.3


def test_shipped_configs_derive_part_stiffness():
    """Geometry-model parts of the shipped rigs give positive stiffness (U-joints: no moment)."""
    for path in (SMEARF, SECRL, SECRL_SHORT):
        cfg = load_config(path)
        parts = [c for c in cfg.couplings if c.model != 'explicit']
        parts += [m for b in cfg.bodies for m in b.mounts if m.model != 'explicit']
        assert parts, path
        for part in parts:
            derived = components.derived_stiffness(part, cfg.materials)
            free = {'angular'} if part.model == 'ujoint' else set()
            assert all(derived.pop(k) == 0.0 for k in free)
            derived.pop('speed_ratio', None)
            assert derived and all(v > 0 for v in derived.values()), (path, part)


def _campbell(path):
    model = studies.build(studies.load_document(path))
    op = model.config.operating_range
    return model, campbell(model, np.linspace(0.0, 1.25 * op.max, 15), count=14)


@pytest.mark.slow
def test_secrl_long_shaft_whirl_split_and_criticals_in_range():
    """Heavy multilayer shaft: lateral forward/backward split > 5 %, a 1X critical in range."""
    model, result = _campbell(SECRL)
    low, high = result.operating_range_rpm
    lateral = [m for m in result.modes if m.family == 'lateral']
    forward = min((m for m in lateral if m.whirl == 'forward'), key=lambda m: m.frequency_hz[0])
    backward = min((m for m in lateral if m.whirl == 'backward'), key=lambda m: m.frequency_hz[0])
    assert forward.frequency_hz[0] == pytest.approx(backward.frequency_hz[0], rel=0.02)
    assert forward.frequency_hz[-1] > forward.frequency_hz[0]
    assert backward.frequency_hz[-1] < backward.frequency_hz[0]
    assert (forward.frequency_hz[-1] - backward.frequency_hz[-1]) / forward.frequency_hz[0] > 0.05
    inside = [c for c in result.critical_speeds
              if c.family == 'lateral' and c.order == 1.0 and low <= c.rpm <= high]
    assert inside


@pytest.mark.slow
def test_secrl_short_shaft_moves_lateral_criticals_out_of_range():
    """Short light shaft: no lateral critical of any order in the operating range, margin kept."""
    model, result = _campbell(SECRL_SHORT)
    low, high = result.operating_range_rpm
    assert not [c for c in result.critical_speeds
                if c.family == 'lateral' and low <= c.rpm <= high]
    top_order = max(result.orders)
    lowest = min(m.frequency_hz.min() for m in result.modes if m.family == 'lateral')
    # the lowest lateral mode stays above the highest order line by > 15 % at max speed
    assert lowest > 1.15 * top_order * high / 60.0
