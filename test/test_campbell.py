"""Campbell tracking through crossings and critical-speed intersections."""
import math

from helpers import overhung_doc
import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.campbell import campbell
from rotor_model.config import load_config

RPM = 60 / (2 * math.pi)


def _overhung(torsion_k):
    return build_model(load_config(overhung_doc(torsion_k)))


@pytest.mark.slow
def test_tracking_survives_a_crossing_and_criticals_hit_the_order_lines():
    model = _overhung(torsion_k=1.0e4)
    result = campbell(model, np.linspace(0, 9000, 46) / RPM, count=5)
    torsional = [m for m in result.modes if m.family == 'torsional']
    forward = [m for m in result.modes if m.whirl == 'forward' and m.family == 'lateral']
    assert len(torsional) == 1 and forward
    f_t = torsional[0].frequency_hz
    # the torsional track stays flat while the forward lateral track crosses it
    assert np.ptp(f_t) < 1e-6 * f_t[0]
    rising = forward[0].frequency_hz
    assert (rising[0] - f_t[0]) * (rising[-1] - f_t[0]) < 0
    one_x = [c for c in result.critical_speeds
             if c.mode_index == torsional[0].index and c.order == 1.0]
    assert len(one_x) == 1
    assert one_x[0].rpm == pytest.approx(60 * f_t[0], rel=1e-9)
    two_x = [c for c in result.critical_speeds
             if c.mode_index == torsional[0].index and c.order == 2.0]
    assert two_x[0].rpm == pytest.approx(30 * f_t[0], rel=1e-9)
    assert all(c.family != 'rigid' for c in result.critical_speeds)


def test_gyroscopic_split_forward_up_backward_down():
    model = _overhung(torsion_k=1e5)
    result = campbell(model, np.linspace(0, 6000, 13) / RPM, count=4)
    lateral = [m for m in result.modes if m.family == 'lateral'][:2]
    whirls = {m.whirl: m.frequency_hz for m in lateral}
    assert whirls['forward'][-1] > whirls['forward'][0]
    assert whirls['backward'][-1] < whirls['backward'][0]
    assert whirls['forward'][0] == pytest.approx(whirls['backward'][0], rel=1e-4)


def test_rigid_modes_are_flagged_never_critical():
    model = _overhung(torsion_k=0.0)
    result = campbell(model, np.linspace(0, 3000, 7) / RPM, count=4)
    assert result.modes[0].family == 'rigid'
    assert np.all(result.modes[0].frequency_hz == 0)
    assert all(c.mode_index != 0 for c in result.critical_speeds)
