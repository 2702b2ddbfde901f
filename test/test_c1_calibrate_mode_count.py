"""
Calibrate solves enough modes to hold every peak's mode (default SmEARF).

A correlation names each peak's mode by ``model_hz``. calibrate solved only
the lowest 3n + 6 modes (15 for three peaks); the 351.8 Hz flywheel-tilt mode
is SmEARF's 15th elastic mode and fell outside, so its 352.4 Hz peak was
followed to the 339.9 Hz shaft pair instead (before 339.85 Hz, -3.6 %).
"""
import pytest
from rotor_model import studies
from rotor_model.config import load_document
from rotor_monitor.shipped import config_path

CONFIG = config_path('smearf_4hp.yaml')
MOUNTS = 'bodies.engine_block.mounts.stiffness_scale'


def test_a_peak_named_above_the_lowest_modes_keeps_its_mode():
    """The 352.4 Hz peak starts on the 351.8 Hz mode the correlation named, and stays there."""
    measured = [studies.MeasuredMode(55.41, 'body', 49.28),
                studies.MeasuredMode(92.42, 'body', 81.70),
                studies.MeasuredMode(352.42, 'lateral', 351.84)]
    document = load_document(CONFIG)
    result = studies.calibrate(document, measured, [MOUNTS], [(0.5, 3.0)])
    top = result.rows[-1]
    assert top['before_hz'] == pytest.approx(351.84, abs=0.05)
    assert abs(top['after_error_pct']) < 0.5
    assert result.after[MOUNTS] == pytest.approx(1.3, rel=0.02)
