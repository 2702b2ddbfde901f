"""Alarm state machines: delays, hysteresis, critical-speed approach/dwell/pass, health, drift."""
from helpers import (
    bad_data_run,
    critical,
    drift_comparator,
    RAD_S_PER_RPM,
    resonance_blocks,
    S,
    sample_prediction,
)
import numpy as np
import pytest
from rotor_model.results import CampbellResult, TrackedMode
from rotor_monitor.alarms import (
    AlertDangerAlarm,
    CriticalSpeedConfig,
    CriticalSpeedMonitor,
    FirstOut,
    ModelDriftConfig,
    ModelDriftMonitor,
    SetpointConfig,
    SpeedRate,
    VibrationLevelMonitor,
)
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig
from rotor_monitor.analysis.prediction import ModeTable
from rotor_monitor.records import (
    AlarmStatus,
    ERROR,
    ModesAtSpeed,
    OK,
    Prediction,
    SpeedSample,
    STALE,
    WARN,
)

RATE_WINDOW_S = 1.0  # the speed-rate window of CriticalSpeedMonitor


def run_speed(monitor, times_s, rpms):
    """Feed a speed trace; return (events, level after each sample)."""
    events, levels = [], []
    for t, rpm in zip(times_s, rpms):
        events += monitor.update(int(t * S), float(rpm))
        levels.append(monitor.level)
    return events, levels


def test_alert_danger_delays_and_hysteresis():
    """On-delay filters short excursions; hysteresis and off-delay hold the alarm."""
    alarm = AlertDangerAlarm(SetpointConfig(alert=4.5, danger=7.1, hysteresis=0.05,
                                            on_delay_s=1.0, off_delay_s=2.0))
    t = 0
    for value in (5.0, 5.0, 1.0):  # 0.5 s above alert, then back: no alarm
        assert alarm.update(value, t) == OK
        t += S // 4
    for k in range(5):  # 1 s above: alert
        alarm.update(5.0, t + k * S // 4)
    assert alarm.level == WARN
    t += 2 * S
    for k in range(20):  # inside the hysteresis band (4.4 > 4.5 * 0.95): stays WARN
        assert alarm.update(4.4, t + k * S // 2) == WARN
    t += 10 * S
    alarm.update(4.0, t)
    assert alarm.update(4.0, t + S) == WARN  # off-delay 2 s not over
    assert alarm.update(4.0, t + 2 * S) == OK
    alarm.update(9.0, t + 3 * S)  # straight to danger after the on-delay, both latched
    assert alarm.update(9.0, t + 4 * S) == ERROR
    assert alarm.update(float('nan'), t + 5 * S) == ERROR
    with pytest.raises(ValueError, match='alert=5 must be <= danger=1'):
        SetpointConfig(alert=5, danger=1)


def test_critical_speed_fast_run_up_is_an_event_not_a_trip():
    """A 500 rpm/s run-up through 3000 rpm +-10 % warns while inside, reports a pass, no ERROR."""
    monitor = CriticalSpeedMonitor(CriticalSpeedConfig(dwell_time_s=5.0, off_delay_s=0.2))
    monitor.set_critical_speeds([critical()])
    t = np.arange(0, 8, 0.01)
    events, levels = run_speed(monitor, t, 1500 + 500 * t)
    assert ERROR not in levels
    rpm = 1500 + 500 * t
    inside = (rpm >= 3000 / 1.1) & (rpm <= 3000 / 0.9)  # API 684: margin of the running speed
    assert np.all(np.array(levels)[inside] == WARN)
    assert levels[-1] == OK
    passes = [e for e in events if e.kind == 'critical_pass']
    assert len(passes) == 1 and passes[0].message.startswith('run-up through critical speed 3000')
    assert '500 rpm/s' in passes[0].message or '49' in passes[0].message


def test_critical_speed_dwell_at_steady_speed_trips_after_dwell_time():
    """Holding 2950 rpm inside the margin trips ERROR once dwell_time_s is spent quasi-steady."""
    monitor = CriticalSpeedMonitor(CriticalSpeedConfig(dwell_time_s=5.0))
    monitor.set_critical_speeds([critical()])
    t = np.arange(0, 10, 0.05)
    rpm = np.minimum(2000 + 1000 * t, 2950)  # margin entered at 3000 / 1.1 = 2727 rpm
    events, levels = run_speed(monitor, t, rpm)
    levels = np.array(levels)
    t_in = t[np.argmax(rpm >= 3000 / 1.1)]
    t_hold = 0.95  # 2950 rpm reached; the 1 s rate window lags by at most RATE_WINDOW_S
    assert t_in == pytest.approx(0.75)
    assert np.all(levels[t < t_in - 1e-9] == OK)
    assert np.all(levels[(t >= t_in - 1e-9) & (t < t_hold + 5 - 1e-9)] == WARN)
    assert np.all(levels[t >= t_hold + 5 + RATE_WINDOW_S] == ERROR)
    dwell = [e for e in events if e.kind == 'critical_dwell']
    assert len(dwell) == 1 and dwell[0].level == ERROR and 'quasi-steady' in dwell[0].message
    assert (t_hold + 5) * S <= dwell[0].stamp_ns <= (t_hold + 5 + RATE_WINDOW_S) * S
    assert 'dwelling' in monitor.status().message
    assert abs(float(monitor.status().values['speed_rate_rpm_s'])) < 1.0


def test_critical_speed_slow_sweep_is_a_pass_not_a_dwell():
    """A 40 rpm/s run-up with tach noise spends 15 s in the 10 % margin: WARN and a pass only."""
    monitor = CriticalSpeedMonitor(CriticalSpeedConfig(dwell_time_s=5.0, steady_rate_rpm_s=20.0))
    monitor.set_critical_speeds([critical()])
    t = np.arange(0, 30, 0.01)
    rpm = 2400 + 40 * t + np.random.default_rng(1).normal(0.0, 3.0, t.size)
    events, levels = run_speed(monitor, t, rpm)
    levels = np.array(levels)
    inside = (rpm >= 3000 / 1.1 + 10) & (rpm <= 3000 / 0.9 - 10)
    assert np.ptp(t[inside]) > 14.0 and np.all(levels[inside] == WARN)
    assert ERROR not in levels and levels[-1] == OK
    passes = [e for e in events if e.kind == 'critical_pass']
    assert len(passes) == 1 and passes[0].level == WARN and '(40 rpm/s)' in passes[0].message


def test_critical_speed_dwell_accumulates_over_holds_and_caps_slow_sweeps():
    """Two 3 s holds in one margin add up past dwell_time_s; a 25 rpm/s crawl trips by time."""
    cfg = CriticalSpeedConfig(dwell_time_s=5.0, max_inside_time_s=15.0)
    monitor = CriticalSpeedMonitor(cfg)
    monitor.set_critical_speeds([critical()])
    # 100 rpm/s with holds at 2900 and 3100 rpm, 3.5 s each (about 3 s each once the 1 s rate
    # window has seen it): 6 s quasi-steady in all.
    t = np.arange(0, 20, 0.01)
    rpm = np.interp(t, [0, 5, 8.5, 10.5, 14, 20], [2400, 2900, 2900, 3100, 3100, 3800])
    events, levels = run_speed(monitor, t, rpm)
    dwell = [e for e in events if e.kind == 'critical_dwell']
    assert len(dwell) == 1 and 'quasi-steady' in dwell[0].message
    assert 10.5 * S < dwell[0].stamp_ns < 14 * S  # during the second hold, not the first
    assert [e.level for e in events if e.kind == 'critical_pass'] == [ERROR]
    # 25 rpm/s (never quasi-steady) through 2727-3333 rpm takes 24 s > max_inside_time_s.
    monitor = CriticalSpeedMonitor(cfg)
    monitor.set_critical_speeds([critical()])
    t = np.arange(0, 50, 0.01)
    events, levels = run_speed(monitor, t, 2500 + 25 * t)
    dwell = [e for e in events if e.kind == 'critical_dwell']
    t_in = (3000 / 1.1 - 2500) / 25
    assert len(dwell) == 1 and 'max_inside_time_s 15 s' in dwell[0].message
    assert dwell[0].stamp_ns == pytest.approx((t_in + 15) * S, abs=0.02 * S)
    assert ERROR not in levels[:int((t_in + 14.9) * 100)]
    with pytest.raises(ValueError, match='max_inside_time_s=0'):
        CriticalSpeedConfig(max_inside_time_s=0)
    with pytest.raises(ValueError, match='steady_rate_rpm_s=-1'):
        CriticalSpeedConfig(steady_rate_rpm_s=-1)


def test_speed_rate_is_robust_to_a_bad_sample():
    """The median slope over 1 s reads a 50 rpm/s ramp within 1 rpm/s despite a 300 rpm spike."""
    rate = SpeedRate(window_s=1.0, update_s=0.0)
    assert np.isnan(rate.rpm_s)
    for k, t in enumerate(np.arange(0, 2, 0.01)):
        rate.append(int(t * S), 1000 + 50 * t + (300.0 if k == 180 else 0.0))
    assert rate.rpm_s == pytest.approx(50.0, abs=1.0)
    slow = SpeedRate(window_s=1.0, update_s=0.0)  # one sample every 2 s: the last two
    for t in (0.0, 2.0, 4.0):
        slow.append(int(t * S), 1000 + 30 * t)
    assert slow.rpm_s == pytest.approx(30.0)


def test_critical_speed_approach_hysteresis_and_coast_down():
    """Approach and retreat is not a pass; hysteresis keeps WARN at the margin edge; coast-down."""
    monitor = CriticalSpeedMonitor(CriticalSpeedConfig(hysteresis_pct=1.0, off_delay_s=0.0))
    monitor.set_critical_speeds([critical()])
    # Up to 2740 rpm (inside: 9.5 %), back to 2710 (10.7 %, inside margin + hysteresis),
    # then 2600 (15.4 %: out).
    events, levels = run_speed(monitor, [0, 1, 2, 3, 4], [2500, 2740, 2710, 2600, 2600])
    assert levels == [OK, WARN, WARN, OK, OK]
    assert [e.kind for e in events] == ['level', 'level', 'critical_approach', 'level']
    # A coast-down 3500 -> 2500 recognised from above; a jump between samples too.
    events, _ = run_speed(monitor, [5, 6, 7, 8, 9], [3500, 3100, 2950, 2800, 2500])
    assert any(e.kind == 'critical_pass' and 'coast-down' in e.message for e in events)
    events, levels = run_speed(monitor, [10, 10.1], [2500, 3400])
    assert [e.kind for e in events if e.kind != 'level'] == ['critical_pass']
    assert 'between two speed samples' in events[0].message
    # A step from outside straight onto the critical speed is an entry, not a pass.
    events, _ = run_speed(monitor, [11], [2000])  # 3400 -> 2000: coast-down between samples
    assert [e.kind for e in events] == ['critical_pass']
    events, levels = run_speed(monitor, [12], [3000.0000001])
    assert levels == [WARN] and [e.kind for e in events] == ['level']


def test_critical_speed_stale_and_implausible_speed():
    """No speed -> STALE (never ERROR); a spike into the margin is implausible and ignored."""
    monitor = CriticalSpeedMonitor(CriticalSpeedConfig(stale_timeout_s=1.0,
                                                       max_acceleration_rpm_s=2000.0))
    monitor.set_critical_speeds([critical()])
    assert monitor.level == STALE
    run_speed(monitor, [0.0, 0.1, 0.2], [1000, 1000, 1000])
    assert monitor.level == OK
    events, levels = run_speed(monitor, [0.3, 0.4], [3000, 1000])  # 20000 rpm/s spike
    assert levels == [OK, OK] and monitor.implausible == 1
    events = monitor.tick(int(1.5 * S))
    assert monitor.level == STALE and events[0].level == STALE
    assert monitor.status().message == 'no speed data'
    # The rate history is gone too: a restart does not mix old and new speeds.
    assert np.isnan(monitor.rate.rpm_s)
    run_speed(monitor, [5.0, 5.1], [3000, 3000])
    assert monitor.level == WARN and monitor.rate.rpm_s == 0.0


def test_vibration_level_multiplier_while_passing():
    """Setpoints are multiplied while passing a critical; the ISO 20816 zone is reported."""
    level = VibrationLevelMonitor('de_y', SetpointConfig(4.5, 7.1, on_delay_s=0.0),
                                  passing_multiplier=2.0)
    level.update(6.0, 0, passing=True)
    assert level.alarm.level == OK
    status = level.status()
    assert status.values['zone'] == 'C' and status.values['alert_mm_s'] == '9.00'
    level.update(6.0, S, passing=False)
    assert level.alarm.level == WARN


def test_first_out_marks_the_first_source():
    """The first source to alarm keeps the first-out mark until every source is OK."""
    first = FirstOut()
    first.update([AlarmStatus('a', OK, ''), AlarmStatus('b', WARN, '')])
    first.update([AlarmStatus('a', ERROR, ''), AlarmStatus('b', WARN, '')])
    marked = first.mark([AlarmStatus('a', ERROR, ''), AlarmStatus('b', WARN, '')])
    assert marked[0].values == {'first_out': 'danger'} and marked[1].values == {
        'first_out': 'alert'}
    first.update([AlarmStatus('a', OK, ''), AlarmStatus('b', STALE, '')])
    assert first.alert is None and first.danger is None


def test_model_drift_warns_naming_mode_and_error():
    """A resonance at 53 Hz against a predicted 48 Hz raises WARN naming mode 0 and +10 %."""
    comp = drift_comparator()
    comp.on_prediction(sample_prediction(48.0))
    for speed, block in resonance_blocks(53.0, 8.0, 1200.0):
        comp.on_speed(speed)
        comp.on_vibration(block)
    status = next(s for s in comp.statuses() if s.source == 'model_drift')
    assert status.level == WARN
    assert 'mode 0 (lateral forward) predicted 48.0 Hz' in status.message
    err = float(status.values['mode_0_error_pct'])
    assert err == pytest.approx(100 * (53.0 / 48.0 - 1), abs=1.5)


def test_model_drift_ok_when_the_model_matches():
    """The same resonance predicted at 52.5 Hz stays OK; the 1x line (20 Hz) is not taken."""
    comp = drift_comparator()
    comp.on_prediction(sample_prediction(52.5))
    for speed, block in resonance_blocks(53.0, 8.0, 1200.0):
        comp.on_speed(speed)
        comp.on_vibration(block)
    status = next(s for s in comp.statuses() if s.source == 'model_drift')
    assert status.level == OK and abs(float(status.values['mode_0_error_pct'])) < 2.0


def test_bad_data_is_counted_and_never_trips_critical_speed():
    """NaN, clipped, flat, gaps, time going backwards and NaN speed: counted, no false alarm."""
    comp = drift_comparator()
    comp.on_prediction(sample_prediction(48.0))  # critical at 2880 rpm +- 10 %
    pairs = list(resonance_blocks(90.0, 6.0, 1200.0))
    for k, (speed, block) in enumerate(pairs):
        if k == 5:
            block.samples = block.samples.copy()
            block.samples[10, 0] = np.nan
        if k == 8:
            block.samples = np.clip(block.samples * 1e4, -490.3, 490.3)  # clipped
        if k == 11:
            block.samples = np.zeros_like(block.samples)  # flat-lined
        if k == 14:
            continue  # a gap of one block
        comp.on_speed(speed)
        comp.on_vibration(block)
        if k == 16:
            comp.on_vibration(pairs[3][1])  # time going backwards
            comp.on_speed(SpeedSample(speed.stamp_ns + 1, ('engine',), np.array([np.nan])))
            comp.on_speed(SpeedSample(speed.stamp_ns + 2, ('engine',),
                                      np.array([2880 * RAD_S_PER_RPM])))  # implausible jump
    statuses = {s.source: s for s in comp.statuses()}
    health = statuses['sensor_health/de_y'].values
    assert (health['nonfinite_blocks'], health['clipped_blocks'], health['flat_blocks']) == (
        '1', '1', '1')
    assert (health['gaps'], health['time_backwards']) == ('1', '1')
    assert statuses['sensor_health/speed'].values['nonfinite'] == '1'
    assert statuses['sensor_health/speed'].values['implausible'] == '1'
    assert statuses['critical_speed'].level == OK
    assert all(e.level != ERROR for e in comp.log if e.source == 'critical_speed')
    assert np.isfinite(float(statuses['vibration_level/de_y'].values['velocity_rms_mm_s']))
    comp.tick(pairs[-1][1].stamp_ns + 3 * S)
    statuses = {s.source: s for s in comp.statuses()}
    assert statuses['critical_speed'].level == STALE
    assert statuses['sensor_health/de_z'].level == STALE


def test_health_levels_kept_between_changes_equal_fresh_levels():
    """The kept (source, level) list always equals the levels of freshly built statuses."""
    comp = drift_comparator()
    checked = 0
    for _ in bad_data_run(comp):
        kept = comp.health.levels(comp.channels)
        fresh = [(s.source, s.level) for s in comp.health.statuses(comp.channels)]
        assert kept == fresh
        checked += 1
    assert checked > 20
    kinds = {e.source: e.level for e in comp.log}
    assert kinds['sensor_health/de_y'] in (OK, WARN, STALE)


def test_order_tracks_off_changes_no_alarm():
    """Without the comparator's order amplitudes every event and level is the same."""
    on, off = drift_comparator(), Comparator(
        ComparatorConfig(spectrum=drift_comparator().config.spectrum,
                         drift=drift_comparator().config.drift, order_tracks=False))
    with_orders = [out for step in bad_data_run(on) for out in step]
    without = [out for step in bad_data_run(off) for out in step]
    assert [(e.stamp_ns, e.source, e.level, e.message) for e in on.log] == \
        [(e.stamp_ns, e.source, e.level, e.message) for e in off.log]
    assert len(on.log) > 5
    assert any(out.orders for out in with_orders) and not any(out.orders for out in without)
    levels_on = [o for out in with_orders for frame in out.overall for o in frame]
    levels_off = [o for out in without for frame in out.overall for o in frame]
    assert [o.velocity_rms_mm_s for o in levels_on] == [o.velocity_rms_mm_s for o in levels_off]
    assert np.isfinite([o.amplitude_1x_mm_s for o in levels_on]).any()
    assert np.isnan([o.amplitude_1x_mm_s for o in levels_off]).all()


def test_mode_table_interpolates_as_np_interp():
    """ModeTable.at equals np.interp of every mode, clamped outside the Campbell grid."""
    speeds = np.array([0.0, 3000.0, 6000.0])
    modes = [TrackedMode(0, 'lateral', 'forward', np.array([40.0, 50.0, 45.0]),
                         np.array([0.02, 0.03, 0.01])),
             TrackedMode(1, 'torsional', 'none', np.array([80.0, 80.5, 81.0]),
                         np.array([0.05, 0.05, 0.04]))]
    camp = CampbellResult(speeds, modes, [1.0], [], (600.0, 1800.0))
    table = ModeTable(Prediction([], camp, 'test'))
    for rpm in (-10.0, 0.0, 777.7, 3000.0, 4500.5, 6000.0, 1e6):
        at = table.at(rpm)
        for values, field in ((at.frequency_hz, 'frequency_hz'),
                              (at.damping_ratio, 'damping_ratio')):
            expected = [np.interp(rpm, speeds, getattr(m, field)) for m in modes]
            np.testing.assert_allclose(values, expected, rtol=1e-13)
        assert list(at.mode_index) == [0, 1] and at.family == ('lateral', 'torsional')
    assert np.isnan(table.at(float('nan')).frequency_hz).all()


def modes_at(frequencies_hz, first=1):
    """Return a ModesAtSpeed of lateral modes numbered from ``first`` at the frequencies."""
    f = np.asarray(frequencies_hz, float)
    return ModesAtSpeed(3000.0, np.arange(first, first + f.size), f, np.full(f.size, 0.02),
                        ('lateral',) * f.size, ('forward',) * f.size)


def run_drift(monitor, modes, peaks_hz, seconds, band_hz=None):
    """Feed the same spectrum peaks every 0.5 s; return the seconds spent in WARN."""
    warn = 0.0
    for k in range(int(seconds / 0.5)):
        monitor.update(int(k * 0.5 * S), peaks_hz, modes, [50.0], band_hz)
        warn += 0.5 if monitor.level == WARN else 0.0
    return warn


def test_model_drift_pairs_one_peak_with_one_mode_within_its_separation():
    """
    The demo's case (issue 13.12): one peak belongs to one mode.

    The true rig is 5 % stiffer, so mode 3 (29.8 Hz predicted) shows at
    30.5 Hz and mode 4 (36.5 Hz) has no peak in this spectrum.

    Nearest-peak matching within 25 % paired mode 4 with 30.5 Hz and reported
    '-16.4 %' (WARN); now the peak belongs to mode 3 (+2.3 %, OK) and mode 4,
    which has no peak within half its separation, is not judged.
    """
    monitor = ModelDriftMonitor(ModelDriftConfig(on_delay_s=2.0))
    assert run_drift(monitor, modes_at([29.8, 36.5, 61.0], 3), [30.5, 62.4], 20.0) == 0.0
    status = monitor.status()
    assert status.level == OK and 'mode_4_error_pct' not in status.values
    assert float(status.values['mode_3_error_pct']) == pytest.approx(
        100 * (30.5 / 29.8 - 1), abs=0.05)
    # A real drift still warns: the lone mode 3 peak 8 % high.
    monitor = ModelDriftMonitor(ModelDriftConfig(on_delay_s=2.0))
    assert run_drift(monitor, modes_at([29.8, 36.5, 61.0], 3), [32.2, 62.4], 20.0) > 15.0
    assert 'mode 3 (lateral forward) predicted 29.8 Hz, measured 32.2 Hz' in \
        monitor.status().message


def test_model_drift_modes_above_the_band_take_no_peak():
    """
    A small rig's modes 8-13 (991-1230 Hz, band to 1000 Hz) against one 982 Hz peak.

    Before, all six were matched with 982 Hz and the alarm stayed WARN for 88 of
    100 s; now only the 991 Hz mode pairs (-0.9 %) and the alarm stays OK.
    """
    modes = modes_at([310.0, 520.0, 640.0, 700.0, 820.0, 905.0, 950.0, 991.0, 1040.0, 1090.0,
                      1140.0, 1190.0, 1230.0])  # modes 1-13
    monitor = ModelDriftMonitor(ModelDriftConfig(on_delay_s=2.0))
    assert run_drift(monitor, modes, [982.0], 100.0, band_hz=(10.0, 1000.0)) == 0.0
    values = monitor.status().values
    assert [k for k in values if k.endswith('_error_pct')] == ['mode_8_error_pct']
    assert float(values['mode_8_error_pct']) == pytest.approx(100 * (982 / 991 - 1), abs=0.05)
