"""
Types of the rotor_monitor cores (issue 16, item 3): what the annotations promise holds.

``ModesAtSpeed.family`` / ``whirl`` carry the ``Family`` / ``Whirl`` Literal types of
rotor_model.results (one definition), so mypy refuses a misspelt family; the live commands
(simulate, demo, up, alarms), which ``test_types`` leaves out of its mypy run, type-check;
the sensor-health monitor says which channels it watches without its private fields being
read.
"""
import os
import subprocess
import sys
import typing

from helpers import resonance_blocks, sample_prediction
import pytest
from rotor_model.results import FAMILIES, Family, Whirl, WHIRLS
from rotor_monitor.analysis.comparator import Comparator
from rotor_monitor.analysis.prediction import modes_at
from rotor_monitor.records import ModesAtSpeed

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_modes_at_speed_uses_the_result_literals():
    """family/whirl are tuples of rotor_model.results Family/Whirl, not of bare str."""
    hints = typing.get_type_hints(ModesAtSpeed)
    assert hints['family'] == tuple[Family, ...]
    assert hints['whirl'] == tuple[Whirl, ...]
    modes = modes_at(sample_prediction(), 3000.0)
    assert modes.family and set(modes.family) <= set(FAMILIES)
    assert set(modes.whirl) <= set(WHIRLS)


def test_sensor_health_channels_reads_the_watched_names():
    """SensorHealthMonitor.channels lists every vibration channel the comparator has seen."""
    comparator = Comparator()
    assert comparator.health.channels == ()
    for speed, block in resonance_blocks(48.0, 1.0, 2880.0, start_s=1_767_225_600.0):
        comparator.on_speed(speed)
        comparator.on_vibration(block)
    assert comparator.health.channels == tuple(block.channels)
    assert len(block.channels) >= 2


def _mypy(*args: str) -> subprocess.CompletedProcess:
    """Run mypy with the project's mypy.ini from the repository root."""
    return subprocess.run([sys.executable, '-m', 'mypy', '--config-file', 'mypy.ini', *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_mypy_refuses_a_misspelt_family(tmp_path):
    """A ModesAtSpeed built with a family that is not a Family is a type error."""
    snippet = tmp_path / 'ty1_bad_family.py'
    snippet.write_text(
        'import numpy as np\n'
        'from rotor_monitor.records import ModesAtSpeed\n'
        "ModesAtSpeed(1.0, np.zeros(1), np.zeros(1), np.zeros(1), ('laterall',), ('forward',))\n"
        "ModesAtSpeed(1.0, np.zeros(1), np.zeros(1), np.zeros(1), ('lateral',), ('forward',))\n")
    done = _mypy(str(snippet))
    errors = [line for line in done.stdout.splitlines() if ': error:' in line]
    assert len(errors) == 1 and ':3:' in errors[0] and 'laterall' in errors[0], done.stdout
