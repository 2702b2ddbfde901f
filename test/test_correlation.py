"""Test correlation: the synthetic hammer test of a perturbed rig is found by the correlation."""
import importlib.util
import os

import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.cli import main
from rotor_model.config import load_config
from rotor_model.correlation import correlate, frac, plot_overlay
from rotor_model.errors import RotorModelError
from rotor_model.measured import load_measured, select
from rotor_model.modal import modes
import yaml

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data')
CONFIG = os.path.join(DATA, 'hammer_rig.yaml')
UFF = os.path.join(DATA, 'hammer_measured.uff')
CSV = os.path.join(DATA, 'hammer_measured_pb_y.csv')


def generator():
    """Load the module that made the measured files (its perturbation is the truth)."""
    spec = importlib.util.spec_from_file_location(
        'make_hammer_data', os.path.join(DATA, 'make_hammer_data.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='module')
def case():
    """Nominal and true models, the measured FRFs and the nominal correlation."""
    gen = generator()
    nominal = build_model(load_config(CONFIG))
    true = build_model(load_config(gen.perturbed_config()))
    outputs = list(gen.OUTPUTS)
    measured = select(load_measured(UFF), outputs)
    result = correlate(nominal, measured, gen.INPUT, outputs)
    return gen, nominal, true, measured, result


def elastic(model):
    """Non-rigid mode frequencies (Hz) of a model at 0 rpm."""
    return np.array([m.frequency_hz for m in modes(model, 0.0, 20) if not m.is_rigid])


@pytest.mark.slow
def test_correlation_finds_the_perturbation(case):
    """
    Every measured peak pairs with a model mode; errors equal the known perturbation.

    The true rig has 20 % stiffer mounts and 10 % softer bearings b1, b2: the
    block modes come out ~8 % low in the nominal model, the shaft mode ~1 % high.
    """
    gen, nominal, true, _, result = case
    assert result.unpaired_hz == []
    assert len(result.pairs) == 4
    f_true, f_nominal = elastic(true), elastic(nominal)
    for pair in result.pairs:
        j = int(np.argmin(np.abs(f_nominal - pair.mode_hz)))
        expected_pct = 100 * (f_nominal[j] / f_true[j] - 1)
        isolated = np.sum(np.abs(f_true / f_true[j] - 1) < 0.03) == 1
        # Peak picking on noisy 0.5 Hz data: 0.3 % for isolated modes, 1.5 % for a close pair.
        tolerance = 0.3 if isolated else 1.5
        assert abs(pair.measured_hz / f_true[j] - 1) * 100 < tolerance
        assert abs(pair.error_pct - expected_pct) < tolerance
    first = result.pairs[0]
    assert first.family == 'body' and -9.5 < first.error_pct < -7.5
    shaft = [p for p in result.pairs if p.family == 'lateral' and p.measured_hz < 200][0]
    assert 0.6 < shaft.error_pct < 1.3


@pytest.mark.slow
def test_true_model_correlates_to_noise_level(case):
    """Against the true rig: frequency errors < 0.6 % and FRAC > 0.99; nominal FRAC lower."""
    gen, _, true, measured, nominal_result = case
    result = correlate(true, measured, gen.INPUT, list(gen.OUTPUTS))
    assert max(abs(p.error_pct) for p in result.pairs) < 0.6
    for name in gen.OUTPUTS:
        assert result.frac[name] > 0.99
        assert nominal_result.frac[name] < result.frac[name] - 0.05


@pytest.mark.slow
def test_csv_file_gives_the_same_data_and_modes(case):
    """The CSV copy of pb_y holds the UFF record's data and pairs the same model modes."""
    gen, nominal, _, measured, result = case
    csv, = load_measured(CSV)
    assert (csv.output, csv.kind, csv.reference) == ('pb_y', 'accelerance', gen.INPUT)
    np.testing.assert_allclose(csv.frequency_hz, measured[0].frequency_hz, rtol=1e-5)
    np.testing.assert_allclose(csv.values, measured[0].values, rtol=1e-6)
    csv_result = correlate(nominal, [csv], gen.INPUT, ['pb_y'])
    assert sorted(p.mode_index for p in csv_result.pairs) == sorted(
        p.mode_index for p in result.pairs if 'pb_y' in p.outputs)


def test_frac_closed_forms():
    """FRAC ignores scaling and drops with a frequency shift."""
    f = np.linspace(1.0, 100.0, 400)
    h = 1 / (50.0 ** 2 - f ** 2 + 1j * 2.0 * f)
    assert frac(h, (3 - 2j) * h) == pytest.approx(1.0, abs=1e-12)
    shifted = 1 / (52.0 ** 2 - f ** 2 + 1j * 2.0 * f)
    assert frac(h, shifted) < 0.5
    with pytest.raises(RotorModelError, match='zero'):
        frac(h, np.zeros_like(h))


@pytest.mark.slow
def test_band_must_overlap(case):
    """A band outside the measured grid is an error naming both ranges."""
    gen, nominal, _, measured, _ = case
    with pytest.raises(RotorModelError, match='1-400 Hz does not overlap the requested 500-600'):
        correlate(nominal, measured, gen.INPUT, list(gen.OUTPUTS), freq_range_hz=(500, 600))


@pytest.mark.slow
def test_correlate_cli_table_plot_and_calibration_peaks(case, tmp_path, capsys):
    """The CLI prints the table, writes the overlay PNG and the measured-peaks YAML."""
    gen, _, _, _, result = case
    plot, peaks = tmp_path / 'overlay.png', tmp_path / 'peaks.yaml'
    assert main(['correlate', CONFIG, '--measured', UFF, '--input', gen.INPUT,
                 '--output', ','.join(gen.OUTPUTS), '--plot', str(plot),
                 '--peaks-yaml', str(peaks)]) == 0
    out = capsys.readouterr().out
    assert 'FRAC block_y' in out and 'measured Hz' in out
    assert plot.stat().st_size > 20000
    document = yaml.safe_load(peaks.read_text())
    assert document['speed_rpm'] == 0.0
    assert [p['frequency_hz'] for p in document['measured']] == pytest.approx(
        [p.measured_hz for p in result.pairs], abs=1e-3)
    assert {p['family'] for p in document['measured']} == {'body', 'lateral'}
    assert main(['correlate', CONFIG, '--measured', UFF, '--input', gen.INPUT,
                 '--output', 'pb_y,nope', '--plot', str(plot)]) == 2
    assert 'no FRF for output(s) nope' in capsys.readouterr().err
    # the measured peaks feed model updating, which recovers the stiffer mounts
    updated = tmp_path / 'calibrated.yaml'
    assert main(['calibrate', CONFIG, '--measured', str(peaks), '--params',
                 'bodies.engine_block.mounts.stiffness_scale,bearings.b1.stiffness_scale',
                 '--output', str(updated)]) == 0
    fitted = yaml.safe_load(updated.read_text())
    scales = {m['stiffness_scale'] for m in fitted['bodies'][0]['mounts']}
    assert len(scales) == 1 and scales.pop() == pytest.approx(gen.MOUNT_SCALE, rel=0.02)


@pytest.mark.slow
def test_overlay_plot_single_output(case, tmp_path):
    """The overlay plot also draws a single output."""
    gen, nominal, _, measured, _ = case
    result = correlate(nominal, measured[:1], gen.INPUT, [gen.OUTPUTS[0]])
    plot_overlay(result, tmp_path / 'one.png')
    assert (tmp_path / 'one.png').stat().st_size > 10000
