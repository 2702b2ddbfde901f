"""
The per-speed-sample path is short and gives the same alarms as the full step (issue 15).

Most samples of a 100 Hz tach change no critical-speed band and no alarm
level: the CriticalSpeedMonitor takes them as quiet steps (no band stepped)
and the Comparator compares only the levels a speed sample can move. Both
are checked here against the full step on random speed histories (a
monitor whose quiet steps are switched off) and by counting the work done.
"""
from helpers import bad_data_run, critical, drift_comparator, RAD_S_PER_RPM, S, sample_prediction
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rotor_model.errors import ConfigError
from rotor_monitor.alarms import CriticalSpeedConfig, CriticalSpeedMonitor
from rotor_monitor.analysis.comparator import Comparator
from rotor_monitor.records import OK, SpeedSample

MS = 1_000_000


def watching(criticals, config=CriticalSpeedConfig(), quiet=True):
    """Return a CriticalSpeedMonitor of ``criticals``; ``quiet`` False: every step is full."""
    monitor = CriticalSpeedMonitor(config)
    monitor.set_critical_speeds(criticals)
    if not quiet:
        monitor._edges = None  # what band_edges gives for margins it cannot describe
    return monitor


def event_rows(events):
    """Return the events as comparable tuples (stamp, source, level, kind, message)."""
    return [(e.stamp_ns, e.source, e.level, e.kind, e.message) for e in events]


@st.composite
def speed_histories(draw):
    """Return (config, critical speeds, [(stamp_ns, rpm or None for a tick)])."""
    config = CriticalSpeedConfig(
        dwell_time_s=draw(st.sampled_from([0.0, 0.05, 0.3, 2.0])),
        hysteresis_pct=draw(st.sampled_from([0.0, 1.0, 3.0])),
        off_delay_s=draw(st.sampled_from([0.0, 0.02, 0.5])),
        max_inside_time_s=draw(st.sampled_from([0.2, 1.0, 60.0])),
        steady_rate_rpm_s=draw(st.sampled_from([0.0, 20.0, 500.0])),
        max_acceleration_rpm_s=draw(st.sampled_from([2000.0, 1e6])))
    criticals = [critical(rpm=draw(st.floats(400.0, 4000.0)),
                          margin=draw(st.sampled_from([0.0, 2.0, 10.0, 26.0])), mode=i)
                 for i in range(draw(st.integers(1, 8)))]
    rpm = draw(st.floats(300.0, 4500.0))
    stamp = 1_000 * S
    steps = []
    for _ in range(draw(st.integers(20, 300))):
        kind = draw(st.sampled_from(['ramp'] * 6 + ['hold', 'jump', 'gap', 'tick', 'edge']))
        stamp += draw(st.sampled_from([1, 10, 10, 10, 30])) * MS
        if kind == 'gap':
            stamp += 2 * S  # longer than the stale timeout
        if kind == 'tick':
            steps.append((stamp, None))
            continue
        if kind == 'ramp':
            rpm += draw(st.floats(-15.0, 15.0))
        elif kind == 'jump':
            rpm += draw(st.floats(-400.0, 400.0))
        elif kind == 'edge':  # land on a band edge, a critical speed or next to one
            c = draw(st.sampled_from(criticals))
            k = draw(st.sampled_from([0.0, c.required_margin_pct or 15.0,
                                      (c.required_margin_pct or 15.0) + config.hysteresis_pct]))
            rpm = c.rpm / (1.0 + draw(st.sampled_from([-1.0, 1.0])) * k / 100.0) * (
                1.0 + draw(st.sampled_from([0.0, 1e-12, -1e-12, 1e-9, -1e-9])))
        steps.append((stamp, max(rpm, 1.0)))
    return config, criticals, steps


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(speed_histories())
def test_quiet_steps_give_the_events_and_levels_of_the_full_step(history):
    """Same events, levels and status at every sample as a monitor that steps every band."""
    config, criticals, steps = history
    fast, full = watching(criticals, config), watching(criticals, config, quiet=False)
    for k, (stamp, rpm) in enumerate(steps):
        if rpm is None:
            assert event_rows(fast.tick(stamp)) == event_rows(full.tick(stamp))
        else:
            assert event_rows(fast.update(stamp, rpm)) == event_rows(full.update(stamp, rpm))
        assert (fast.level, fast.passing, fast.implausible) == \
            (full.level, full.passing, full.implausible)
        if k % 17 == 0:  # a status adds the quiet steps' steady time to the stays
            assert fast.status() == full.status()
    assert fast.status() == full.status()


def dense_run_up(monitor, seconds=75.0, rpm_s=45.0):
    """Run ``monitor`` up at ``rpm_s`` from 600 rpm at 100 Hz; return its events."""
    events = []
    for i in range(int(seconds * 100)):
        events += monitor.update(1_000 * S + i * 10 * MS, 600.0 + rpm_s * i / 100.0)
    return events


def test_a_run_up_through_dense_criticals_steps_the_bands_on_few_samples(monkeypatch):
    """Of a 100 Hz run-up through 20 overlapping margins, under 5 % of samples step a band."""
    criticals = [critical(rpm=700.0 + 110.0 * i, margin=15.0 + i % 3, mode=i) for i in range(20)]
    full = watching(criticals, quiet=False)
    expected = dense_run_up(full)
    monitor = watching(criticals)
    stepped = []
    candidates = CriticalSpeedMonitor._candidates

    def counted(self, rpm, was_stale):
        stepped.append(rpm)
        return candidates(self, rpm, was_stale)
    monkeypatch.setattr(CriticalSpeedMonitor, '_candidates', counted)
    assert event_rows(dense_run_up(monitor)) == event_rows(expected)
    assert sum(e.kind == 'critical_pass' for e in expected) == 20
    assert len(stepped) < 0.05 * 7500, len(stepped)
    assert monitor.status() == full.status()


def test_a_speed_sample_that_moves_no_level_builds_no_source_list(monkeypatch):
    """Speed samples at a constant speed off every critical: the level list is built rarely."""
    comp = Comparator()
    comp.on_prediction(sample_prediction(48.0))  # a critical at 2880 rpm
    built = []
    sources = Comparator._sources

    def counted(self, *args):
        built.append(1)
        return sources(self, *args)
    monkeypatch.setattr(Comparator, '_sources', counted)
    for i in range(1000):
        comp.on_speed(SpeedSample(1_000 * S + i * 10 * MS, ('engine',),
                                  np.array([1000.0 * RAD_S_PER_RPM])))
    # STALE -> OK at the first sample; the kept health levels are taken again once a second.
    assert len(built) <= 1 + 12, len(built)
    assert {(e.source, e.level) for e in comp.log} >= {('critical_speed', OK),
                                                       ('sensor_health/speed', OK)}


def test_speed_only_outputs_give_the_events_of_full_outputs(monkeypatch):
    """A run with bad blocks, a stale gap and ticks logs the same events as full outputs."""
    def run():
        comp = drift_comparator()
        rows = [event_rows(out.events) for outs in bad_data_run(comp) for out in outs]
        return rows, event_rows(comp.log), comp.level_key(), comp.statuses()
    fast = run()
    finish = Comparator._finish

    def full(self, out, stamp_ns=None, **_):
        return finish(self, out, stamp_ns)
    monkeypatch.setattr(Comparator, '_finish', full)
    assert fast == run()
    assert any(row for row in fast[0])


def test_a_negative_or_nan_hysteresis_is_refused_naming_the_field():
    """A margin exit below the entry (or NaN) has no meaning: one error naming hysteresis_pct."""
    for bad in (-1.0, float('nan')):
        with pytest.raises(ConfigError, match='hysteresis_pct=.*must be >= 0'):
            CriticalSpeedConfig(hysteresis_pct=bad)
