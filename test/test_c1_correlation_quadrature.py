"""
Hammer-test correlation on the default SmEARF (engine on a disc coupling, report fig. 18).

The "true" rig has its mounts x1.3 and the flex disk c6 x0.85 (issue 13.2);
the hammer strikes the pillow-block shaft at ``pb_z``. Two defects of the
correlation showed there:

* the deflection shape at a peak was the whole complex FRF, which at the
  driving point is its residual: the 352 Hz flywheel-tilt peak paired with
  the 339.9 Hz shaft pair (-3.6 %). The quadrature part pairs it with the
  flywheel tilt mode (351.8 Hz);
* the peak no mode explains (291.5 Hz, a local maximum between
  antiresonances) went into the calibration document without its mode, which
  switched calibrate off the correlation's pairing and fitted it.
"""
import pytest
from rotor_model import studies
from rotor_model.cli import main
from rotor_model.config import load_document
from rotor_model.correlation import correlate, measured_peaks_document
from rotor_model.measured import load_measured, select
from rotor_monitor.shipped import config_path

CONFIG = config_path('smearf_4hp.yaml')
OUTPUTS = ['block_z', 'block_face_z', 'pb_z']
HAMMER = 'pb_z'


@pytest.fixture(scope='module')
def correlation(tmp_path_factory):
    """Correlate the nominal model with the truth's synthetic hammer test."""
    tmp = tmp_path_factory.mktemp('c1_quadrature')
    truth = studies.set_parameter(studies.set_parameter(
        load_document(CONFIG), 'bodies.engine_block.mounts.stiffness_scale', 1.3),
        'couplings.c6.stiffness_scale', 0.85)
    studies.write_document(truth, tmp / 'true.yaml')
    csv = tmp / 'hammer.csv'
    assert main(['frf', str(tmp / 'true.yaml'), '--input', HAMMER, '--output', ','.join(OUTPUTS),
                 '--kind', 'accelerance', '--freqs', '1:400:1600', '--csv', str(csv),
                 '--quiet']) == 0
    model = studies.build(load_document(CONFIG))
    return model, correlate(model, select(load_measured(str(csv)), OUTPUTS), HAMMER, OUTPUTS)


@pytest.mark.slow
def test_each_peak_pairs_with_its_own_mode(correlation):
    """Block modes with block modes, shaft pairs with shaft pairs, 352 Hz with the flywheel."""
    _, result = correlation
    by_peak = {round(p.measured_hz): p for p in result.pairs}
    assert sorted(by_peak) == [55, 92, 125, 227, 352]
    assert by_peak[55].family == by_peak[92].family == 'body'
    assert by_peak[125].family == by_peak[227].family == 'lateral'
    # the flywheel's tilt mode (351.8 Hz nominal, 352.0 in the truth), not the 339.9 Hz pair
    assert by_peak[352].mode_hz == pytest.approx(351.8, abs=0.5)
    assert all(abs(p.error_pct) < 12.0 for p in result.pairs)


@pytest.mark.slow
def test_unpaired_peaks_stay_out_of_the_calibration(correlation):
    """The calibration document fits only paired peaks; the rest are listed as unmatched."""
    _, result = correlation
    assert [round(f) for f in result.unpaired_hz] == [291]
    document = measured_peaks_document(result, 'hammer.csv')
    assert all(p['model_hz'] > 0 and 'mode_index' in p for p in document['measured'])
    assert [round(p['frequency_hz']) for p in document['unmatched']] == [291]
    assert len(document['measured']) == len(result.pairs)
