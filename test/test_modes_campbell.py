"""Default analysis range, refined crossings, instability onsets, whole pairs, Campbell legend."""
import json
import math
import pathlib

from helpers import overhung_doc
import numpy as np
import pytest
from rotor_model import api684
from rotor_model.assembly import build_model
from rotor_model.campbell import campbell, critical_speeds, default_speeds, RANGE_FACTOR
from rotor_model.cli import main
from rotor_model.commands.critical_speeds import fmt_zeta, print_analysis
from rotor_model.config import load_config
from rotor_model.modal import modes, same_physical_mode
from rotor_model.plots import _campbell_legend, plot_campbell
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
RPM = 60 / (2 * math.pi)


def _overhung(operating_range=True):
    """Return the undamped overhung rotor of test_campbell (torsion support 1e5 N·m/rad)."""
    return overhung_doc(1e5, operating_range)


def test_default_grid_covers_the_largest_api684_margin():
    cfg = load_config(_overhung())
    top = default_speeds(cfg)[-1] * RPM
    assert top >= 8000 * (1 + api684.MAX_MARGIN_ABOVE_PCT / 100)
    assert top == pytest.approx(RANGE_FACTOR * 8000)
    assert np.diff(default_speeds(cfg) * RPM).max() <= 0.025 * 8000 + 1e-9


@pytest.mark.slow
def test_short_shaft_2x_backward_critical_beyond_1_25_x_is_listed_as_a_violation():
    model = build_model(load_config(str(ROOT / 'config' / 'secrl_yasa_short_shaft.yaml')))
    result = campbell(model)
    hits = [c for c in result.critical_speeds if c.order == 2.0 and c.family == 'lateral'
            and c.whirl == 'backward' and 6700 < c.rpm < 7000]
    assert len(hits) == 1
    crit = hits[0]
    assert crit.rpm == pytest.approx(6883, rel=5e-3)
    assert crit.required_margin_pct == pytest.approx(26.0)
    assert crit.actual_margin_pct == pytest.approx(25.1, abs=0.3)
    assert crit.actual_margin_pct < crit.required_margin_pct      # a violation
    assert '1.30 x the maximum operating speed 5500 rpm' in result.speed_range_note


@pytest.mark.slow
def test_without_operating_range_the_output_says_which_range_was_used(tmp_path, capsys):
    config = tmp_path / 'overhung.yaml'
    config.write_text(yaml.safe_dump(_overhung(operating_range=False)))
    assert main(['critical-speeds', str(config), '--count', '4']) == 0
    out = capsys.readouterr().out
    assert f'default speed grid 0-{RANGE_FACTOR * 6000:.0f} rpm' in out
    assert 'no operating_range in the config' in out
    assert main(['critical-speeds', str(config), '--count', '4', '--speeds', '0:3000:7',
                 '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['speed_range_rpm'] == pytest.approx([0.0, 3000.0]) and not doc['speed_range_note']
    assert 'damped natural frequency' in doc['mode_order']


@pytest.mark.slow
def test_crossings_are_refined_by_a_solve_at_the_crossing():
    model = build_model(load_config(_overhung()))
    coarse = campbell(model, np.linspace(0, 9000, 7) / RPM, count=4)
    fine = campbell(model, np.linspace(0, 9000, 361) / RPM, count=4)

    def one_x_forward(found):
        return [c.rpm for c in found if c.order == 1.0 and c.whirl == 'forward'
                and c.family == 'lateral']
    exact = one_x_forward(fine.critical_speeds)[0]
    refined = one_x_forward(coarse.critical_speeds)[0]
    linear = one_x_forward(critical_speeds(coarse))[0]     # grid interpolation only
    assert abs(refined / exact - 1) < 2e-3
    assert abs(linear / exact - 1) > 5 * abs(refined / exact - 1)


@pytest.mark.slow
def test_secrl_first_forward_lateral_mode_loses_its_damping_near_6800_rpm(capsys):
    model = build_model(load_config(str(ROOT / 'config' / 'secrl_yasa.yaml')))
    result = campbell(model, np.linspace(0, 8000, 33) / RPM)
    assert len(result.instability_onsets) == 1
    onset = result.instability_onsets[0]
    mode = result.modes[onset.mode_index]
    assert (onset.family, onset.whirl) == ('lateral', 'forward')
    first_forward = min((m for m in result.modes if m.family == 'lateral'
                         and m.whirl == 'forward'), key=lambda m: m.frequency_hz[0])
    assert mode is first_forward
    assert onset.rpm == pytest.approx(6800, abs=150)
    assert onset.min_damping_rpm == 8000
    assert onset.min_damping_ratio == pytest.approx(-1.05e-3, rel=0.05)
    assert onset.mechanism.startswith('rotating damping')
    print_analysis(result)
    out = capsys.readouterr().out
    assert 'UNSTABLE: mode' in out and f'{onset.rpm:.0f} rpm' in out
    labels = [h.get_label() for h in _campbell_legend(result)]
    assert any(f'unstable above {onset.rpm:.0f} rpm' in label for label in labels)
    assert onset.as_dict()['mechanism'] == onset.mechanism


def test_undamped_rotor_has_no_onset_and_shows_zero_damping(tmp_path, capsys):
    model = build_model(load_config(_overhung()))
    result = campbell(model, np.linspace(0, 9000, 10) / RPM, count=4)
    assert result.instability_onsets == []
    assert all(np.all(m.damping_ratio == 0.0) for m in result.modes)
    config = tmp_path / 'overhung.yaml'
    config.write_text(yaml.safe_dump(_overhung()))
    assert main(['modes', str(config), '--count', '6', '--speed', '3000']) == 0
    out = capsys.readouterr().out
    assert '-0.0000' not in out and ' 0 ' in out
    assert fmt_zeta(-0.0) == '0' and fmt_zeta(0.0) == '0'
    assert fmt_zeta(-3e-5) == '-3.0e-05' and fmt_zeta(0.0312) == '0.0312'


def test_the_tracked_count_never_splits_a_lateral_pair():
    model = build_model(load_config(_overhung()))
    # at 0 rpm: the rigid-free spectrum starts with the first lateral pair
    result = campbell(model, np.linspace(0, 6000, 5) / RPM, count=1)
    assert [m.whirl for m in result.modes] == ['backward', 'forward']


@pytest.mark.slow
def test_campbell_legend_names_every_style_and_marker(tmp_path):
    model = build_model(load_config(str(ROOT / 'config' / 'example_rig.yaml')))
    result = campbell(model, np.linspace(0, 7500, 16) / RPM, count=10)
    labels = [h.get_label() for h in _campbell_legend(result)]
    assert 'no whirl (planar or non-lateral)' in labels
    assert 'critical outside API 684 margin' in labels
    assert 'critical inside API 684 margin' in labels
    path = tmp_path / 'campbell.png'
    plot_campbell(result, path, 'example')
    assert path.stat().st_size > 20000


def test_model_node_prediction_uses_the_library_default_grid():
    from rotor_monitor.analysis.prediction import compute_prediction
    prediction = compute_prediction(_overhung(), n_modes=4, n_speeds=9)
    assert prediction.campbell.speeds_rpm[-1] == pytest.approx(RANGE_FACTOR * 8000)


@pytest.mark.slow
def test_example_rig_keeps_both_planes_of_its_anisotropic_lateral_pair():
    """The 264.6 Hz mode's other plane is 274.9 Hz, not its neighbour: both are tracked."""
    model = build_model(load_config(str(ROOT / 'config' / 'example_rig.yaml')))
    result = campbell(model, np.linspace(0, 7800, 9) / RPM, count=12)
    start = [m.frequency_hz[0] for m in result.modes]
    solved = modes(model, 0.0, 20)
    tracked = [m for m in solved if any(abs(m.frequency_hz - f) < 1e-6 * m.frequency_hz
                                        for f in start)]
    partners = [(a, b) for a in tracked for b in solved
                if a is not b and same_physical_mode(model, a, b)]
    assert any(b.frequency_hz - a.frequency_hz > 0.03 * a.frequency_hz for a, b in partners)
    for a, b in partners:
        assert b in tracked, f'{a.frequency_hz:.2f} Hz tracked without its pair partner'


def test_cross_coupled_bearing_destabilises_forward_whirl_and_is_named():
    """k_yz = -k_zy = q > 0 pushes the orbit along +x rotation: forward whirl grows."""
    doc = _overhung()
    doc['bearings'][1]['k'].update({'yz': 2e7, 'zy': -2e7})
    result = campbell(build_model(load_config(doc)), np.linspace(0, 9000, 7) / RPM, count=4)
    assert result.instability_onsets
    for onset in result.instability_onsets:
        assert onset.whirl == 'forward' and onset.from_start and onset.rpm == 0.0
        assert onset.mechanism == 'cross-coupled bearings (b2)'
    backward = [m for m in result.modes if m.whirl == 'backward']
    assert backward and all(np.all(m.damping_ratio > 0) for m in backward)
