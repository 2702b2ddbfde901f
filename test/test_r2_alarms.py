"""
The alarms package by monitor (issue 16): modules, keyword construction, no poking, kept levels.

Each monitor lives in its own module and ``rotor_monitor.alarms`` re-exports the same
objects; records with many fields are built by keyword; the comparator asks the
SensorHealthMonitor for a rejection reason instead of diffing its counters; the kept
sensor-health levels are dropped only when a level can change, and always equal the
levels of freshly built statuses.
"""
import importlib
from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st
import numpy as np
import pytest
import rotor_monitor.alarms as alarms
from rotor_monitor.alarms import (
    BlockCheck,
    CriticalSpeedConfig,
    ModelDriftConfig,
    SensorHealthConfig,
    SensorHealthMonitor,
    SetpointConfig,
)
from rotor_monitor.analysis.comparator import Comparator
from rotor_monitor.records import SpeedSample, STALE, VibrationBlock, WARN

S = 1_000_000_000
FS = 1000.0
BLOCK = 100  # samples: 0.1 s at FS
PACKAGE = Path(alarms.__file__).parent

# Where each public name is defined (one module per monitor).
HOMES = {
    'threshold': ('AlertDangerAlarm', 'SetpointConfig'),
    'critical_speed': ('CriticalSpeedConfig', 'CriticalSpeedMonitor', 'separation_pct'),
    'speed_rate': ('SpeedRate',),
    'vibration': ('ISO_20816_ZONES_MM_S', 'VibrationLevelMonitor'),
    'model_drift': ('ModelDriftConfig', 'ModelDriftMonitor'),
    'sensor_health': ('BlockCheck', 'SensorHealthConfig', 'SensorHealthMonitor'),
    'first_out': ('FirstOut',),
}


def test_every_monitor_has_its_module_and_the_package_re_exports_it():
    """The names importers use come from rotor_monitor.alarms and are the modules' own objects."""
    for module, names in HOMES.items():
        mod = importlib.import_module(f'rotor_monitor.alarms.{module}')
        for name in names:
            assert getattr(alarms, name) is getattr(mod, name), (module, name)
    assert sorted(alarms.__all__) == sorted(n for names in HOMES.values() for n in names)
    assert not (PACKAGE / 'monitors.py').exists()
    sizes = {p.name: len(p.read_text().splitlines()) for p in PACKAGE.glob('*.py')}
    assert max(sizes.values()) <= 400, sizes


def test_records_with_many_fields_are_built_by_keyword():
    """Positional settings are refused (a swapped number would be a silent wrong alarm)."""
    with pytest.raises(TypeError):
        CriticalSpeedConfig(10.0, 1.0)
    with pytest.raises(TypeError):
        SensorHealthConfig(1.0)
    with pytest.raises(TypeError):
        ModelDriftConfig(5.0)
    with pytest.raises(TypeError):
        SetpointConfig(4.5, 7.1, 0.05)  # the two setpoints only may be positional
    with pytest.raises(TypeError):
        BlockCheck(False, False, np.zeros(1, bool), None)
    setpoints = SetpointConfig(4.5, 7.1, hysteresis=0.1, on_delay_s=0.5)
    assert (setpoints.alert, setpoints.danger, setpoints.hysteresis, setpoints.on_delay_s,
            setpoints.off_delay_s) == (4.5, 7.1, 0.1, 0.5, 2.0)
    assert CriticalSpeedConfig(dwell_time_s=3.0).dwell_time_s == 3.0


def speed(t_s, rad_s=100.0):
    """Return a one-shaft SpeedSample at ``t_s`` seconds."""
    return SpeedSample(int(round(t_s * S)), ('shaft',), np.array([rad_s]))


def test_check_speed_names_the_counter_that_rejected_the_sample():
    """'' for a usable sample, else 'nonfinite' / 'time_backwards', each counted once."""
    health = SensorHealthMonitor()
    assert health.check_speed(speed(1.0), 0) == ''
    assert health.check_speed(speed(1.1, np.nan), 0) == 'nonfinite'
    assert health.check_speed(speed(1.0), 0) == 'time_backwards'
    assert health.check_speed(speed(1.2), 0) == ''
    assert health.speed == {'samples': 4, 'nonfinite': 1, 'time_backwards': 1,
                            'implausible': 0}
    assert health.speed_status().level == WARN


def test_the_comparator_counts_malformed_speed_through_the_monitor():
    """A SpeedSample without the reference shaft is rejected and counted as 'malformed'."""
    comparator = Comparator()
    comparator.health.stream_problem('malformed')
    out = comparator.on_speed(SpeedSample(S, (), np.array([])))
    assert out.rejected == 'malformed'
    assert comparator.health.stream['malformed'] == 2
    assert comparator.health.channel_status('de_y').values['malformed'] == '2'
    out = comparator.on_speed(SpeedSample(2 * S, ('engine',), np.array([np.nan])))
    assert out.rejected == 'nonfinite' and comparator.health.speed['nonfinite'] == 1


def block(t_s, channels=('a', 'b'), kind='clean', seed=0):
    """Return a 0.1 s VibrationBlock at ``t_s``: clean noise, 'nan', 'flat' or 'clipped'."""
    samples = np.random.default_rng(seed).normal(0.0, 1.0, (BLOCK, len(channels)))
    if kind == 'nan':
        samples[3, 0] = np.nan
    elif kind == 'flat':
        samples[:, 0] = 0.0
    elif kind == 'clipped':
        samples[:, 0] = 490.3
    return VibrationBlock(int(round(t_s * S)), FS, tuple(channels), samples)


def fresh_levels(health, channels):
    """Return the (source, level) pairs of freshly built statuses."""
    return [(s.source, s.level) for s in health.statuses(channels)]


def test_clean_data_of_fresh_sources_keeps_the_levels_a_problem_drops_them():
    """Levels are recomputed only when a level can change: a problem or data after STALE."""
    health = SensorHealthMonitor()
    channels = ('a', 'b')
    health.check_block(block(0.0))
    health.check_speed(speed(0.0), 0)
    kept = health.levels(channels)
    for k in range(1, 5):   # continuous clean blocks and speed: nothing can change
        health.check_block(block(0.1 * k, seed=k))
        health.check_speed(speed(0.1 * k), 0)
        assert health.levels(channels) is kept
    assert kept == fresh_levels(health, channels)
    health.check_block(block(0.5, kind='nan'))
    levels = health.levels(channels)
    assert levels is not kept and dict(levels)['sensor_health/a'] == WARN
    assert levels == fresh_levels(health, channels)
    health.tick(int(2.0 * S))           # the clock passes the timeout: STALE without new data
    assert dict(health.levels(channels))['sensor_health/b'] == STALE
    health.check_block(block(2.0))      # back from STALE
    assert health.levels(channels) == fresh_levels(health, channels)
    assert dict(health.levels(channels))['sensor_health/b'] != STALE


STEPS = st.lists(st.tuples(
    st.sampled_from(['block', 'nan', 'flat', 'clipped', 'other_channels', 'speed', 'nan_speed',
                     'backwards_speed', 'implausible', 'tick']),
    st.sampled_from([0.0, 0.1, 0.1, 0.1, 0.35, 1.05, 2.5])), min_size=1, max_size=60)


@given(steps=STEPS, listed=st.sampled_from([(), ('a', 'b'), ('b', 'c')]))
def test_kept_levels_always_equal_fresh_levels(steps, listed):
    """Whatever the data, problems and clock do, levels() equals the statuses' levels."""
    health = SensorHealthMonitor(SensorHealthConfig(stale_timeout_s=1.0, hold_s=2.0))
    t = 100.0
    for k, (kind, dt) in enumerate(steps):
        t += dt
        if kind in ('block', 'nan', 'flat', 'clipped'):
            health.check_block(block(t, kind=kind, seed=k))
        elif kind == 'other_channels':
            health.check_block(block(t, channels=('b', 'c'), seed=k))
        elif kind == 'speed':
            health.check_speed(speed(t), 0)
        elif kind == 'nan_speed':
            health.check_speed(speed(t, np.nan), 0)
        elif kind == 'backwards_speed':
            health.check_speed(speed(t - 5.0), 0)
        elif kind == 'implausible':
            health.speed_problem(int(t * S), 'implausible')
        else:
            health.tick(int(t * S))
        assert health.levels(listed) == fresh_levels(health, listed), (k, kind)
