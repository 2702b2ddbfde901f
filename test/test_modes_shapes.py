"""``shapes`` draws one row per physical mode, selected by lateral energy, JSON without a plot."""
import json
import pathlib

import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.cli import main
from rotor_model.commands.shapes import select_modes
from rotor_model.config import load_config
from rotor_model.modal import LATERAL_SHARE, same_physical_mode
from rotor_model.shape_plot import drawn_mode, shape_lines

ROOT = pathlib.Path(__file__).resolve().parents[1]
SECRL = str(ROOT / 'config' / 'secrl_yasa.yaml')


def test_four_distinct_lateral_shapes_as_json_without_a_plot(capsys):
    assert main(['shapes', SECRL, '--family', 'lateral', '--count', '4', '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['plot'] is None and len(doc['modes']) == 4
    freqs = [m['frequency_hz'] for m in doc['modes']]
    assert freqs == sorted(freqs) and len({round(f, 1) for f in freqs}) == 4
    # the modes coupled to the engine block (16-44 % lateral energy) count as lateral
    shares = [m['lateral_share'] for m in doc['modes']]
    assert min(shares) >= LATERAL_SHARE and any(s < 0.5 for s in shares)
    indices = [m['index'] for mode in doc['modes'] for m in mode['members']]
    assert len(indices) == len(set(indices))


@pytest.mark.slow
def test_a_pair_is_one_row_with_both_planes_drawn(tmp_path):
    model = build_model(load_config(SECRL))
    groups = select_modes(model, 0.0, 8, 'lateral')
    pairs = [g for g in groups if len(g) == 2]
    assert pairs, 'the 58 Hz and 229 Hz y/z pairs are in the lowest eight'
    for a, b in pairs:
        assert same_physical_mode(model, a, b)
        lines = shape_lines(model, drawn_mode([a, b]))
        v = np.concatenate([s['v'] for s in lines['shafts'].values()])
        w = np.concatenate([s['w'] for s in lines['shafts'].values()])
        assert np.abs(v).max() > 0.5 and np.abs(w).max() > 0.5
    # no physical mode appears twice
    for g, h in zip(groups[:-1], groups[1:]):
        assert not same_physical_mode(model, g[-1], h[0])
    plot = tmp_path / 'shapes.png'
    assert main(['shapes', SECRL, '--family', 'lateral', '--count', '4',
                 '--plot', str(plot)]) == 0
    assert plot.stat().st_size > 20000
