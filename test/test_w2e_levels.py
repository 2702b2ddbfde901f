"""Alarm levels are an IntEnum, mode families/whirls Literal types; no output changes."""
import json
import os
import subprocess
import sys
from typing import get_args

import pytest
from rotor_model.results import FAMILIES, Family, Whirl, WHIRLS
from rotor_monitor.records import AlarmLevel, ERROR, LEVEL_NAMES, OK, STALE, WARN


def test_levels_are_the_diagnostic_status_values():
    """OK..STALE are AlarmLevel members equal to the DiagnosticStatus bytes 0..3."""
    assert [OK, WARN, ERROR, STALE] == list(AlarmLevel)
    assert [int(level) for level in AlarmLevel] == [0, 1, 2, 3]
    assert [bytes([level]) for level in AlarmLevel] == [b'\x00', b'\x01', b'\x02', b'\x03']
    assert LEVEL_NAMES == ('OK', 'WARN', 'ERROR', 'STALE')


def test_a_decoded_int_level_meets_the_members():
    """An int from a rosbags message (or bytes[0] from rclpy) equals, hashes and indexes alike."""
    decoded = b'\x02'[0]
    assert decoded == ERROR and {ERROR: 'x'}[decoded] == 'x'
    assert LEVEL_NAMES[decoded] == LEVEL_NAMES[ERROR] == 'ERROR'
    assert max(OK, 1, ERROR) is ERROR


def test_level_text_and_json_stay_numbers():
    """Formatting and JSON write the number, as with the plain ints before."""
    assert f'{WARN}' == str(WARN) == '1'
    assert json.dumps({'level': STALE, str(WARN): 0}) == '{"level": 3, "1": 0}'


def test_families_and_whirls_come_from_the_literal_types():
    """The tuples the CLI and the wire codes index are the Literal types' values, in order."""
    assert FAMILIES == get_args(Family) == ('rigid', 'lateral', 'torsional', 'axial', 'body',
                                            'coupled')
    assert WHIRLS == get_args(Whirl) == ('forward', 'backward', 'none')


@pytest.mark.slow
def test_importing_the_plot_modules_keeps_the_callers_backend():
    """rotor_model.plots / shape_plot leave matplotlib's backend as the importer chose it."""
    code = ('import matplotlib; matplotlib.use("svg"); '
            'import rotor_model.plots, rotor_model.shape_plot; print(matplotlib.get_backend())')
    env = {k: v for k, v in os.environ.items() if k != 'MPLBACKEND'}
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == 'svg'
