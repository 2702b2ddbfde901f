"""
Replay pairing on simulator runs (issue 13.7 and 13.12).

* An unperturbed simulated run-up of smearf_4hp.yaml to 6000 rpm (operating
  range 1500-4000 rpm) must match its own model: before, the prediction
  stopped at the default grid (5000 rpm), a 1x critical predicted at 4493
  rpm was 'matched' to a resonance at 5300 rpm (-15.2 %) and two resonances
  above 5000 rpm were unexplained.
* The README's end-to-end example (example rig, uniform +5 % truth): its
  --calibrate-out fed to calibrate paired 22.18 Hz with a 29.11 Hz mode
  (+31 %) and fitted mounts x0.69, c1 x3.7.
"""
import json

import pytest
from rotor_model.cli import main as model_main
from rotor_monitor.analysis.resonance_pairing import calibration_document
from rotor_monitor.cli import main as monitor_main
from rotor_monitor.offline.replay import replay, ReplaySettings
from rotor_monitor.shipped import config_path
import yaml

SMEARF = config_path('smearf_4hp.yaml')
EXAMPLE = config_path('example_rig.yaml')
SETTINGS = ReplaySettings(progress=False)


def simulated_replay(root, config, perturb, profile):
    """Simulate a run of ``config`` as a bag under ``root`` and replay it; return the result."""
    bag = root / 'bag'
    assert monitor_main(['simulate', '--config', config, '--truth-perturb', perturb,
                         '--sample-rate', '2048', '--profile', profile, '--bag', str(bag)]) == 0
    return replay(str(bag), config, SETTINGS)


@pytest.mark.slow
def test_unperturbed_run_matches_its_own_model(tmp_path):
    """Every observed critical within 2 %, none unexplained, the grid covers the run."""
    result = simulated_replay(tmp_path, SMEARF, '0', 'runup:500:6000:60s')
    top = result.measured_range_rpm[1]
    assert top > 5900.0
    assert max(result.prediction.campbell.speeds_rpm) >= top
    matched = [c for c in result.comparisons if c.status == 'matched']
    assert len(matched) >= 10
    worst = max(abs(c.error_pct) for c in matched)
    assert worst <= 2.0, [(c.predicted.order, c.predicted.rpm, c.measured.rpm) for c in matched]
    assert all(c.predicted.order == c.measured.order for c in matched)
    assert result.unpaired == [], [(m.order, m.rpm, m.unmatched_reason)
                                   for m in result.unpaired]
    # Resonances above the old 5000 rpm grid are explained by criticals there (on the disc-
    # coupling rig one is observable: 1.5x of the crank/hub tilt mode at 5270 rpm; the 1.5x
    # crossings of the 130.7 Hz shaft pair have AF 530-1600, a half-power band of 3-10 rpm).
    assert sum(c.measured.rpm > 5000.0 for c in matched) >= 1


@pytest.mark.slow
def test_readme_calibrate_out_then_calibrate_fits_the_uniform_truth(tmp_path, capsys):
    """
    Mounts come out at the truth's 1.05 to 2 %; every peak pairs with its own mode.

    The truth is 5 % stiffer everywhere, which two parameters cannot express
    exactly: c1 absorbs the rest and is only bounded (it was 3.7).
    """
    result = simulated_replay(tmp_path, EXAMPLE, '5%', 'runup:500:3300:40s')
    document = calibration_document(result.resonances, result.comparisons)
    measured = tmp_path / 'measured.yaml'
    measured.write_text(yaml.safe_dump(document, sort_keys=False))
    assert len(document['measured']) >= 3
    capsys.readouterr()
    mounts, c1 = 'bodies.engine_block.mounts.stiffness_scale', 'couplings.c1.stiffness_scale'
    assert model_main(['calibrate', EXAMPLE, '--measured', str(measured), '--params',
                       f'{mounts},{c1}', '--output', str(tmp_path / 'cal.yaml'), '--json']) == 0
    fit = json.loads(capsys.readouterr().out)
    after = {p['path']: p['after'] for p in fit['params']}
    assert after[mounts] == pytest.approx(1.05, rel=0.02)
    assert 0.5 < after[c1] < 2.5
    # Each measured frequency started on the mode its resonance paired with (within 5 %).
    assert all(abs(row['before_error_pct']) < 5.0 for row in fit['modes'])
    assert all(abs(row['after_error_pct']) < 2.5 for row in fit['modes'])
