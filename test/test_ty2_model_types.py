"""
Types of the rotor_model analyses (issue 16, item 3): what the annotations promise holds.

mypy refuses a wrong use of the typed public API (a speed given as a string or None, a result
field used as text, a model where a config belongs; the last two passed while ``frf`` and
``build_model`` were untyped); and the two places where the
annotations showed a hole now refuse instead of returning ``None``: :func:`track_modes` given
a speed with fewer modes than it tracks, :func:`monodromy_magnus` asked for no step.
"""
import os
import subprocess
import sys

import numpy as np
import pytest
from rotor_model.campbell import track_modes
from rotor_model.errors import RotorModelError
from rotor_model.floquet import monodromy_magnus
from rotor_model.results import Mode

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _mode(index: int, frequency_hz: float) -> Mode:
    """Return a lateral mode whose shape is unit vector ``index`` (tells the modes apart)."""
    shape = np.zeros(4, dtype=complex)
    shape[index] = 1.0
    return Mode(index, complex(-0.01, 2 * np.pi * frequency_hz), frequency_hz, 0.01, 0.06,
                'forward', 'lateral', False, shape, {'lateral': 1.0})


def test_track_modes_refuses_a_speed_with_fewer_modes():
    """A speed that solved fewer modes than are tracked is an error, not a None in a track."""
    steps = [[_mode(0, 10.0), _mode(1, 20.0)], [_mode(0, 10.5)]]
    with pytest.raises(RotorModelError, match=r'speed 1 has 1 modes, fewer than the 2 tracked'):
        track_modes(steps, 2)


def test_monodromy_magnus_needs_a_step():
    """Zero Magnus steps is refused (it returned None, not a matrix)."""
    with pytest.raises(RotorModelError, match='Floquet steps 0: need at least 1'):
        monodromy_magnus(lambda t: np.zeros((2, 2)), 1.0, 0)


@pytest.mark.slow
def test_mypy_refuses_wrong_use_of_the_analyses(tmp_path):
    """Bad argument and result types are mypy errors on exactly the bad lines."""
    snippet = tmp_path / 'ty2_misuse.py'
    snippet.write_text(
        'from rotor_model.assembly import build_model\n'
        'from rotor_model.campbell import campbell\n'
        'from rotor_model.config import load_config\n'
        'from rotor_model.forced import frf\n'
        'from rotor_model.modal import modes\n'
        "model = build_model(load_config('rig.yaml'))\n"
        "found = modes(model, '3000 rpm')\n"                              # 7: str speed
        'hz: float = modes(model, 0.0)[0].frequency_hz\n'
        'text: str = campbell(model).critical_speeds[0].rpm\n'           # 9: float as str
        "h = frf(model, 'pb@start:y', ['pb@start:y'], [1.0, 2.0], speed_rad_s=None)\n"  # 10
        'build_model(model)\n')                                          # 11: not a RigConfig
    done = subprocess.run([sys.executable, '-m', 'mypy', '--config-file', 'mypy.ini',
                           str(snippet)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    lines = sorted({int(line.split(':')[1]) for line in done.stdout.splitlines()
                    if ': error:' in line})
    assert lines == [7, 9, 10, 11], done.stdout
