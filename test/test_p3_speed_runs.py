"""
Runs of speed samples taken at once give what one sample at a time gives (issue 15).

Between two vibration blocks or clock ticks a replay hands its speed samples
on as a run (IngestPump ``on_speeds`` -> InputGate -> AlarmReplay.on_speeds
-> Comparator.on_speed_run, which takes a run whole only when no sample of
it could change a band, a staleness or a level). Checked here on random
recordings with bad stamps, gaps, NaN, implausible speeds, band edges and
clock ticks against the same records fed one by one: the same events with
the same stamps, statuses, counters, coverage, gate counts and shaft angle.
"""
from dataclasses import replace

from helpers import critical, make_codec, RAD_S_PER_RPM, S
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
from rotor_model.results import CampbellResult, TrackedMode
from rotor_monitor.alarms import CriticalSpeedConfig
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.pump import IngestPump
from rotor_monitor.ingest.source_base import MemorySource
from rotor_monitor.offline.alarm_replay import AlarmReplay
from rotor_monitor.offline.gate import InputGate
from rotor_monitor.offline.settings import ReplaySettings
from rotor_monitor.records import Prediction, SpeedSample, VibrationBlock
from rotor_monitor.ros.messages import TOPIC_SPEED

MS = 1_000_000
START = 1_767_225_600 * S
CHANNELS = ('de_y', 'de_z')


def prediction(criticals):
    """Return a Prediction of ``criticals`` (one flat Campbell line)."""
    speeds = np.array([0.0, 6000.0])
    mode = TrackedMode(0, 'lateral', 'forward', np.full(2, 50.0), np.full(2, 0.02))
    return Prediction(criticals, CampbellResult(speeds, [mode], [1.0], criticals,
                                                (600.0, 1800.0)), 'test')


@st.composite
def recordings(draw):
    """Return (criticals, CriticalSpeedConfig, [(recording time ns, record)])."""
    config = CriticalSpeedConfig(
        dwell_time_s=draw(st.sampled_from([0.05, 0.3, 2.0])),
        off_delay_s=draw(st.sampled_from([0.0, 0.05, 0.5])),
        max_inside_time_s=draw(st.sampled_from([0.5, 60.0])),
        steady_rate_rpm_s=draw(st.sampled_from([0.0, 20.0, 500.0])),
        max_acceleration_rpm_s=draw(st.sampled_from([3000.0, 1e6])))
    criticals = [critical(rpm=draw(st.floats(600.0, 4000.0)),
                          margin=draw(st.sampled_from([2.0, 10.0, 20.0])), mode=i)
                 for i in range(draw(st.integers(1, 6)))]
    rpm = draw(st.floats(400.0, 4500.0))
    t = START
    items = []
    for _ in range(draw(st.integers(30, 250))):
        kind = draw(st.sampled_from(['ramp'] * 40 + [
            'hold', 'jump', 'gap', 'block', 'nan', 'back', 'far', 'huge', 'edge', 'names']))
        t += draw(st.sampled_from([10, 10, 10, 3, 40])) * MS
        if kind == 'gap':
            t += draw(st.sampled_from([1, 2, 30])) * S // 2
        if kind == 'block':
            samples = np.full((64, 2), 0.1, np.float32) + np.arange(64, dtype=np.float32)[:, None]
            items.append((t, VibrationBlock(t, 6400.0, CHANNELS, samples)))
            continue
        if kind == 'ramp':
            rpm += draw(st.floats(-20.0, 20.0))
        elif kind == 'jump':
            rpm += draw(st.floats(-800.0, 800.0))
        elif kind == 'edge':
            c = draw(st.sampled_from(criticals))
            rpm = c.rpm / (1.0 + draw(st.sampled_from([-1.0, 0.0, 1.0])) *
                           c.required_margin_pct / 100.0)
        rpm = max(rpm, 1.0)
        omega = rpm * RAD_S_PER_RPM
        stamp = t
        if kind == 'back':
            stamp = t - draw(st.sampled_from([0, 10, 500])) * MS
        elif kind == 'far':
            stamp = t + draw(st.sampled_from([-1, 1])) * 100 * S
        names = ('engine',) if kind != 'names' else draw(st.sampled_from([(), ('other', 'x')]))
        velocity = np.full(max(len(names), 1), omega)
        if kind == 'nan':
            velocity[0] = np.nan
        elif kind == 'huge':
            velocity[0] = 1e6
        position = None if draw(st.booleans()) else np.array([(t / S * omega) % (2 * np.pi)] *
                                                             max(len(names), 1))
        items.append((t, SpeedSample(stamp, names, velocity, position)))
    return criticals, config, items


def replay_side(criticals, config):
    """Return (AlarmReplay, InputGate) of a replay with ``config`` for its critical speeds."""
    settings = ReplaySettings(progress=False, comparator=ComparatorConfig(critical=config))
    alarms = AlarmReplay(prediction(criticals), settings)
    gate = InputGate(settings.comparator.stamps, '', alarms.max_rpm)
    return alarms, gate


def state(alarms, gate):
    """Return everything a replay's alarm side keeps, comparable."""
    comp = alarms.comparator
    angle = comp._speed
    c = alarms.coverage
    return ([(e.stamp_ns, e.source, e.level, e.kind, e.message) for e in alarms.events],
            comp.statuses(), comp.health.speed, comp.health.stream, comp.stamps.counts,
            comp.critical.status(), comp.speed_rpm, gate.totals(),
            (c.first_ns, c.last_ns, c.speed_samples, c.speed_first_ns, c.speed_last_ns,
             c.speed_gaps.spans, c.speed_gaps.total_ns, c.blocks),
            alarms.next_tick_ns, angle.size, angle.restarts, angle.phase_reference,
            angle.t[:angle.size].tolist(), angle.angle[:angle.size].tolist())


def runs(items):
    """Yield (kind, items): 'speeds' runs of consecutive SpeedSamples, 'block' single blocks."""
    run = []
    for item in items:
        if isinstance(item[1], SpeedSample):
            run.append(item)
            continue
        if run:
            yield 'speeds', run
            run = []
        yield 'block', [item]
    if run:
        yield 'speeds', run


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(recordings())
def test_runs_through_gate_and_replay_give_what_one_sample_at_a_time_gives(recording):
    """Runs through InputGate and AlarmReplay: the events, statuses and counts of one by one."""
    criticals, config, items = recording
    one, one_gate = replay_side(criticals, config)
    speed, vibration, clock, _ = one_gate.callbacks(one.on_speed, one.on_vibration, one.on_time)
    for time_ns, record in items:
        clock(time_ns)
        (speed if isinstance(record, SpeedSample) else vibration)(record)
    many, many_gate = replay_side(criticals, config)
    speed, vibration, clock, speeds = many_gate.callbacks(
        many.on_speed, many.on_vibration, many.on_time, many.on_speeds)
    for kind, part in runs(items):
        if kind == 'speeds':
            speeds([t for t, _ in part], [r for _, r in part])
        else:
            clock(part[0][0])
            vibration(part[0][1])
    assert state(many, many_gate) == state(one, one_gate)


def steady_recording(n=2000, rpm=1000.0, ramp_rpm_s=5.0):
    """Return [(recording time, SpeedSample)] of a 100 Hz tach, a block every 0.4 s."""
    items = []
    for i in range(n):
        t = START + i * 10 * MS
        omega = (rpm + ramp_rpm_s * i / 100.0) * RAD_S_PER_RPM
        items.append((t, SpeedSample(t, ('engine',), np.array([omega]))))
        if i % 40 == 39:
            items.append((t + MS, VibrationBlock(t + MS, 6400.0, CHANNELS,
                                                 np.ones((64, 2), np.float32))))
    return items


def test_the_pump_hands_on_runs_and_the_comparator_takes_most_of_them_whole(monkeypatch):
    """
    A 100 Hz run-up through a pump with on_speeds: same result, most samples in runs taken whole.

    Runs end at every block and clock tick (0.1 s): about 10 samples each.
    """
    criticals = [critical(rpm=1050.0, margin=2.0), critical(rpm=1400.0, margin=5.0, mode=1)]
    items = steady_recording()
    results = []
    taken = []
    on_speed_run = Comparator.on_speed_run

    def counted(self, samples):
        taken.append(on_speed_run(self, samples))
        return taken[-1]
    monkeypatch.setattr(Comparator, 'on_speed_run', counted)
    for batched in (False, True):
        alarms, gate = replay_side(criticals, CriticalSpeedConfig())
        speed, vibration, clock, speeds = gate.callbacks(alarms.on_speed, alarms.on_vibration,
                                                         alarms.on_time, alarms.on_speeds)
        pump = IngestPump(lambda: MemorySource(items), BlockAssembler(make_codec()), speed,
                          vibration,
                          on_time=clock, on_speeds=speeds if batched else None)
        while pump.step(timeout=0.0, batch=97):
            pass
        assert pump.records == len(items)
        results.append(state(alarms, gate))
    assert results[1] == results[0]
    assert any(e[3] == 'critical_pass' for e in results[0][0])
    assert sum(taken) > 0.8 * 2000, (sum(taken), len(taken))


def test_a_run_with_a_band_edge_inside_is_not_taken_whole():
    """Comparator.on_speed_run takes a run up to a margin edge, changing nothing more."""
    comp = Comparator(replace(ComparatorConfig(), critical=CriticalSpeedConfig()))
    comp.on_prediction(prediction([critical(rpm=1000.0, margin=10.0)]))

    def sample(i, rpm):
        return SpeedSample(START + i * 10 * MS, ('engine',), np.array([rpm * RAD_S_PER_RPM]))
    for i in range(5):
        comp.on_speed(sample(i, 700.0 + i))
    before = (comp.critical.status(), comp.health.speed['samples'], comp._speed.size)
    assert comp.on_speed_run([sample(5, 1000.0 / 1.1 + 1.0), sample(6, 705.0)]) == 0
    assert (comp.critical.status(), comp.health.speed['samples'], comp._speed.size) == before
    assert comp.on_speed_run([sample(5, 705.0), sample(6, 1000.0 / 1.1 + 1.0)]) == 1
    assert comp.health.speed['samples'] == 6 and comp._speed.size == 6
    assert comp.on_speed_run([sample(6, 706.0), sample(7, 707.0)]) == 2
    assert comp.health.speed['samples'] == 8 and comp._speed.size == 8


def test_an_implausible_speed_then_a_far_stamp_on_the_same_topic_are_both_counted():
    """The gate counts into the stamp window's dict of the topic: no KeyError, both kinds."""
    gate = InputGate(ComparatorConfig().stamps, '', 6000.0)
    gate.on_time(START)
    huge = SpeedSample(START, ('engine',), np.array([1e6]))
    far = SpeedSample(START + 100 * S, ('engine',), np.array([100.0]))
    assert not gate.speed(huge) and not gate.speed(far)
    assert gate.totals() == {TOPIC_SPEED: {'implausible_speed': 1, 'future_stamp': 1}}
