"""The rotor-model CLI contract: JSON documents, exit codes, plots."""
import json
import os
import subprocess
import sys

import pytest
from rotor_model.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLE = os.path.join(ROOT, 'config', 'example_rig.yaml')


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_modes_json(capsys):
    doc = _json(capsys, ['modes', EXAMPLE, '--speed', '3000', '--count', '8', '--json'])
    assert doc['speed_rpm'] == 3000
    freqs = [m['frequency_hz'] for m in doc['modes']]
    assert freqs == sorted(freqs) and len(freqs) == 8
    assert doc['modes'][0]['family'] == 'rigid'
    keys = {'index', 'frequency_hz', 'damping_ratio', 'log_dec', 'whirl', 'family'}
    assert set(doc['modes'][1]) == keys


@pytest.mark.slow
def test_campbell_and_critical_speeds_agree(capsys, tmp_path):
    plot = tmp_path / 'campbell.png'
    doc = _json(capsys, ['campbell', EXAMPLE, '--speeds', '0:7500:41', '--json',
                         '--plot', str(plot)])
    assert len(doc['speeds_rpm']) == 41
    assert all(len(m['frequency_hz']) == 41 for m in doc['modes'])
    keys = {'rpm', 'order', 'mode_index', 'frequency_hz', 'family', 'whirl', 'damping_ratio',
            'amplification_factor', 'required_margin_pct', 'actual_margin_pct'}
    assert doc['critical_speeds'] and set(doc['critical_speeds'][0]) == keys
    assert plot.stat().st_size > 20000
    crit = _json(capsys, ['critical-speeds', EXAMPLE, '--speeds', '0:7500:41',
                          '--json'])['critical_speeds']
    assert [round(c['rpm']) for c in crit] == [round(c['rpm']) for c in doc['critical_speeds']]
    for c in crit:
        assert c['rpm'] == pytest.approx(60 * c['frequency_hz'] / c['order'], rel=1e-6)


@pytest.mark.slow
def test_bad_config_exits_2_without_traceback(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(open(EXAMPLE).read().replace('outer_diameter: 50 mm', 'outer_diameter: 50 kg'))
    proc = subprocess.run([sys.executable, '-m', 'rotor_model.cli', 'modes', str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr
    assert 'shafts[0].sections[0].outer_diameter' in proc.stderr and '50 kg' in proc.stderr


def test_validate_prints_a_summary(capsys):
    assert main(['validate', EXAMPLE]) == 0
    out = capsys.readouterr().out
    assert 'OK' in out and 'DOF 240' in out and 'engine_block' in out


def test_bad_counts_and_ranges_are_refused(capsys):
    """A mode count below 1 or an empty speed range is an error, not a silent default."""
    with pytest.raises(SystemExit) as err:
        main(['modes', EXAMPLE, '--count', '0'])
    assert err.value.code == 2 and 'must be at least 1' in capsys.readouterr().err
    assert main(['campbell', EXAMPLE, '--speeds', '5000:1000:9']) == 2
    assert 'MAX > MIN' in capsys.readouterr().err
