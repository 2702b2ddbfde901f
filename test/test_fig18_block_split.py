"""
Report fig. 18 on SmEARF: the engine block's first lateral modes whirl apart with speed.

"The 1st and 2nd lateral modes split into forward and backward whirl pairs due the
engine/flywheel gyroscopic effects which become pronounced due to the relatively soft
engine mounts allowing whirl to occur." The block's pitch (about y) and yaw (about z)
modes are the pair: the flywheel spinning in the block's main bearings couples them by
I_p Ω, so with speed the lower (pitch) branch whirls backward and falls, the upper (yaw)
branch whirls forward and rises. config/smearf_4hp.yaml models the engine coupling
c8-hub-c9 as a double-flex disc coupling; with the former stiff flanges there (git
7764572's smearf_4hp.yaml) the crank could not tilt with the block and both stayed flat
(50.71 -> 50.70 Hz, 74.60 -> 74.56 Hz at 5000 rpm), so every split test here failed.
"""
import math
import pathlib

import numpy as np
import pytest
from rotor_model import studies
from rotor_model.modal import modes

SMEARF = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'smearf_4hp.yaml'
BLOCK_SHARE = 0.5          # body energy fraction of a block-involved mode


@pytest.fixture(scope='module')
def smearf():
    """Return the fig. 18 SmEARF model."""
    return studies.build(studies.load_document(SMEARF))


def block_pair(model, rpm):
    """Return the two lowest elastic modes dominated by the engine block at ``rpm``, ascending."""
    found = [m for m in modes(model, rpm * math.pi / 30, 12)
             if not m.is_rigid and m.energy['body'] > BLOCK_SHARE]
    return sorted(found, key=lambda m: m.frequency_hz)[:2]


def block_tilt_sense(model, mode):
    """+1 forward, −1 backward: orbit sense about +x of the block's tilt (rz, −ry)."""
    base = model.dofs.index('engine_block:y')
    rz, ry = mode.shape[base + 1], mode.shape[base + 3]
    return float(np.sign(np.imag(rz * np.conj(-ry))))


def test_block_pitch_and_yaw_whirl_apart_by_5000_rpm(smearf):
    """Backward branch falls > 2 %, forward rises > 1 %, the pair's gap grows > 3 % of 50 Hz."""
    still, spinning = block_pair(smearf, 0.0), block_pair(smearf, 5000.0)
    pitch, yaw = (m.frequency_hz for m in still)
    backward, forward = (m.frequency_hz for m in spinning)
    assert pitch == pytest.approx(50.0, rel=0.10) and yaw - pitch < 10.0
    assert [m.whirl for m in still] == ['none', 'none']
    assert [m.whirl for m in spinning] == ['backward', 'forward']
    assert [block_tilt_sense(smearf, m) for m in spinning] == [-1.0, 1.0]
    assert backward < 0.98 * pitch and forward > 1.01 * yaw
    assert (forward - backward) - (yaw - pitch) > 0.03 * pitch


def test_block_split_grows_with_speed(smearf):
    """Gyroscopic, not a tracking artefact: the gap widens monotonically 0 -> 5000 rpm."""
    gaps = [np.diff([m.frequency_hz for m in block_pair(smearf, rpm)])[0]
            for rpm in (0.0, 2500.0, 5000.0)]
    assert gaps[0] < gaps[1] < gaps[2]


def test_zero_rpm_modes_still_match_the_hammer_test(smearf):
    """0 rpm: first mode block pitch ~50 Hz, lateral shaft pairs ~130 / ~240 Hz (figs. 15-17)."""
    found = [m for m in modes(smearf, 0.0, 16) if not m.is_rigid]
    first = found[0]
    assert first.family == 'body' and first.frequency_hz == pytest.approx(50.0, rel=0.10)
    base = smearf.dofs.index('engine_block:y')
    tilt = np.abs(first.shape[base:base + 6])       # [y, rz, z, ry, x, rx]
    assert tilt[3] > 5.0 * max(tilt[1], tilt[5])
    for target in (130.0, 240.0):
        pair = sorted((m for m in found if m.family == 'lateral'),
                      key=lambda m: abs(m.frequency_hz - target))[:2]
        assert all(m.frequency_hz == pytest.approx(target, rel=0.10) for m in pair)
        assert all(m.energy['body'] < 0.05 for m in pair)


def test_flywheel_tilt_pair_whirls_apart(smearf):
    """The flywheel's own tilt pair (~350 Hz, outboard of main2) splits > 20 % by 6000 rpm."""
    tilt = [smearf.dofs.index(f'crank@0.17:{d}') for d in ('ry', 'rz')]

    def flywheel_pair(rpm):
        found = [m for m in modes(smearf, rpm * math.pi / 30, 24) if m.family == 'lateral']
        return sorted((m for m in found
                       if np.abs(m.shape[tilt]).max() > 0.5 * np.abs(m.shape).max()),
                      key=lambda m: m.frequency_hz)

    still, spinning = flywheel_pair(0.0), flywheel_pair(6000.0)
    assert len(still) == len(spinning) == 2
    assert all(300.0 < m.frequency_hz < 400.0 for m in still)
    assert [m.whirl for m in spinning] == ['backward', 'forward']
    assert spinning[0].frequency_hz < 0.9 * still[0].frequency_hz
    assert spinning[1].frequency_hz > 1.1 * still[1].frequency_hz
