"""Instability onsets reach the replay: kept through the model/* codecs, stated in the report."""
import types

import pytest
from rotor_model.results import InstabilityOnset
from rotor_monitor.analysis.prediction import as_received, compute_prediction
from rotor_monitor.offline.report import instability_onsets
from rotor_monitor.shipped import config_path


@pytest.mark.slow
def test_as_received_keeps_the_model_onsets():
    """Keep the onsets: SECRL's forward lateral mode is unstable above ~6850 rpm."""
    model = compute_prediction(config_path('secrl_yasa.yaml'), (0.0, 8000.0), n_modes=8,
                               n_speeds=33)
    assert model.campbell.instability_onsets, 'the SECRL model has an onset below 8000 rpm'
    received = as_received(model)
    assert received.campbell.instability_onsets == model.campbell.instability_onsets
    onset = received.campbell.instability_onsets[0]
    assert 6000.0 < onset.rpm < 7600.0 and onset.mechanism.startswith('rotating damping')


def test_report_states_each_onset_and_whether_the_run_went_above_it():
    """The summary box lists every onset with mode, mechanism and the run's top speed."""
    onsets = [InstabilityOnset(rpm=6852.0, mode_index=3, family='lateral', whirl='forward',
                               frequency_hz=61.1, min_damping_ratio=-1.05e-3,
                               min_damping_rpm=8000.0, mechanism='rotating damping (tele)'),
              InstabilityOnset(rpm=9000.0, mode_index=5, family='lateral', whirl='forward',
                               frequency_hz=90.0, min_damping_ratio=-1e-4,
                               min_damping_rpm=9500.0, mechanism='cross-coupled bearings (b1)')]
    result = types.SimpleNamespace(
        measured_range_rpm=(500.0, 7000.0),
        prediction=types.SimpleNamespace(campbell=types.SimpleNamespace(
            instability_onsets=onsets)))
    rows = instability_onsets(result)
    assert [r['rpm'] for r in rows] == [6852.0, 9000.0]
    assert [r['reached'] for r in rows] == [True, False]
    assert rows[0]['mode'] == '3 lateral forward'
    assert rows[1]['mechanism'] == 'cross-coupled bearings (b1)'
