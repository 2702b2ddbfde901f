"""
Hammer-test model updating through frf --csv -> correlate --peaks-yaml -> calibrate (issue 13.2).

The "true" SmEARF rig has its engine mounts x1.3 and the flex disk c6 x0.85.
Before, calibrate re-paired each measured peak with the mode nearest its
``model_hz`` in the *updated* model (the 98.4 Hz peak ended on the former
74.9 Hz yaw mode) and fitted mounts 1.61, c6 0.84. Now the peaks follow the
shapes of the modes the correlation paired them with.

The hammer strikes the pillow-block shaft at its accelerometer (pb_z, a
driving-point FRF), as a test engineer does to identify a coupling: c6 is
seen only through the shaft pairs (125 / 227 Hz in the truth), and a blow on
the block face puts almost nothing into them (their accelerance at pb_z is
0.023 and 0.0009 m/s^2/N from the block face, 0.56 and 1.54 from pb_z), so
there the 125 Hz peak is taken by the 131.8 Hz crank/hub tilt mode next to
it and c6 comes back 0.75. The block's pitch and bounce (55 / 92 Hz) still
show at the block accelerometers and carry the mounts. A z blow excites
the z plane only, so the outputs are the z sensors.
"""
import pytest
from rotor_model import studies
from rotor_model.cli import main
from rotor_model.config import load_document
from rotor_monitor.shipped import config_path

CONFIG = config_path('smearf_4hp.yaml')
MOUNTS = 'bodies.engine_block.mounts.stiffness_scale'
C6 = 'couplings.c6.stiffness_scale'
OUTPUTS = 'block_z,block_face_z,pb_z'
HAMMER = 'pb_z'   # the pillow-block shaft, next to the flex disks: excites the shaft pairs


@pytest.mark.slow
def test_calibrate_recovers_mounts_and_flex_disk_from_synthetic_hammer_data(tmp_path, capsys):
    """Mounts 1.3 and c6 0.85 come back to 2 %; the output keeps the user's comments."""
    truth = studies.set_parameter(studies.set_parameter(load_document(CONFIG), MOUNTS, 1.3),
                                  C6, 0.85)
    studies.write_document(truth, tmp_path / 'true.yaml')
    csv, peaks, out = tmp_path / 'hammer.csv', tmp_path / 'peaks.yaml', tmp_path / 'cal.yaml'
    assert main(['frf', str(tmp_path / 'true.yaml'), '--input', HAMMER, '--output', OUTPUTS,
                 '--kind', 'accelerance', '--freqs', '1:400:1600', '--csv', str(csv)]) == 0
    assert main(['correlate', CONFIG, '--measured', str(csv), '--input', HAMMER,
                 '--output', OUTPUTS, '--peaks-yaml', str(peaks)]) == 0
    # The overlay plot goes next to the measured file, not into the working directory.
    assert (tmp_path / 'hammer_correlation.png').stat().st_size > 20000
    assert main(['calibrate', CONFIG, '--measured', str(peaks), '--params', f'{MOUNTS},{C6}',
                 '--output', str(out)]) == 0
    fitted = load_document(str(out))
    assert studies.get_parameter(fitted, MOUNTS) == pytest.approx(1.3, rel=0.02)
    assert studies.get_parameter(fitted, C6) == pytest.approx(0.85, rel=0.02)
    printed = capsys.readouterr().out
    assert 'updated config written to' in printed
    # Round trip: the source's comments and untouched lines are there as they were.
    source = open(CONFIG, encoding='utf-8').read().splitlines()
    written = out.read_text(encoding='utf-8').splitlines()
    assert written[0].startswith('# calibrated by rotor-model calibrate from smearf_4hp.yaml')
    comments = [line for line in source if line.lstrip().startswith('#')]
    assert comments and all(line in written for line in comments)
    # Key order and every other value as in the source (flow mappings may be re-joined).
    source_doc = load_document(CONFIG)
    for body in fitted['bodies']:
        for mount in body['mounts']:
            del mount['stiffness_scale']
    for coupling in fitted['couplings']:
        coupling.pop('stiffness_scale', None)
    assert fitted == source_doc and list(fitted) == list(source_doc)
