"""Rig simulator: speed profiles, true-rig physics, determinism, DBC round trip, the CLI."""
import argparse
import math
import os

import numpy as np
import pytest
from rotor_model.assembly import build_model
from rotor_model.errors import RotorModelError
from rotor_model.modal import modes
from rotor_monitor.commands import simulate as simulate_cmd
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.can_codec import RigCodec
from rotor_monitor.ingest.sources import BagSource, LogSource
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.shipped import config_path
from rotor_monitor.sim.simulator import (
    channel_map_for,
    Excitation,
    RigSimulator,
    RPM,
    run_frames,
    SpeedProfile,
)

EXAMPLE = config_path('example_rig.yaml')
QUIET = Excitation(broadband_rms_m_s2=0.0, noise_rms_m_s2=0.0)


def test_profile_speed_and_angle_follow_the_closed_form():
    """A ramp 1000 -> 3000 rpm in 10 s: Ω linear, θ = Ω0 t + α t²/2; then steady, then down."""
    profile = SpeedProfile.parse('runup:1000:3000:10s,steady:3000:5 s,coastdown:3000:500:5s')
    assert profile.duration_s == 20.0
    t = np.array([0.0, 2.5, 10.0, 12.0, 20.0])
    np.testing.assert_allclose(profile.speed_rad_s(t) / RPM, [1000, 1500, 3000, 3000, 500])
    w0, alpha = 1000 * RPM, 2000 * RPM / 10.0
    assert profile.angle_rad(2.5) == pytest.approx(w0 * 2.5 + 0.5 * alpha * 2.5 ** 2)
    theta_10 = w0 * 10 + 0.5 * alpha * 100
    assert profile.angle_rad(12.0) == pytest.approx(theta_10 + 3000 * RPM * 2.0)


@pytest.mark.parametrize('text, words', [
    ('runup:1000:6000', 'expected'),
    ('warmup:1000:6000:60s', 'expected'),
    ('runup:6000:1000:60s', 'goes from 6000'),
    ('steady:3000:0s', 'must be > 0'),
    ('runup:1000:6000:60 kg', 'units'),
])
def test_bad_profiles_say_what_is_allowed(text, words):
    """A wrong profile names the segment and the allowed form."""
    with pytest.raises(RotorModelError, match=words):
        SpeedProfile.parse(text)


def test_true_rig_frequencies_are_the_model_scaled_by_the_perturbation():
    """Stiffness x1.05: non-rotating natural frequencies x sqrt(1.05) (light damping)."""
    sim = RigSimulator(EXAMPLE, truth_perturb=0.05)
    nominal = [m for m in modes(build_model(sim.config), 0.0, count=12) if not m.is_rigid]
    truth = sim._flexible_modes(0.0)
    ratio = np.array([t.frequency_hz / n.frequency_hz for t, n in zip(truth, nominal)])
    np.testing.assert_allclose(ratio, math.sqrt(1.05), rtol=2e-3)


def test_unbalance_line_has_the_amplitude_of_the_steady_state_response():
    """At steady 3000 rpm the 1x spectral line equals |response table| at 3000 rpm."""
    sim = RigSimulator(EXAMPLE, excitation=QUIET, sample_rate_hz=2048.0)
    run = sim.synthesize('steady:3000:4s')
    table = sim.response_tables(np.array([2999.0, 3000.0, 3001.0]))
    n = run.t_s.size
    spectrum = np.fft.rfft(run.acceleration.astype(float), axis=0) * 2.0 / n
    freqs = np.fft.rfftfreq(n, 1.0 / run.sample_rate_hz)
    for order, values in table.items():
        line = np.argmin(np.abs(freqs - order * 50.0))
        expected = np.abs(values[1])
        measured = np.abs(spectrum[line])
        # other orders' lines sit elsewhere; float32 storage limits the small ones
        np.testing.assert_allclose(measured, expected, rtol=1e-3, atol=1e-5)


def test_broadband_peaks_sit_at_the_true_not_the_predicted_frequencies():
    """With +10 % stiffness the random response peaks at the true-rig mode frequencies."""
    excitation = Excitation(balance_grade_mm_s=0.0, engine_torque_nm=0.0, engine_force_n=0.0,
                            broadband_rms_m_s2=0.2, noise_rms_m_s2=0.0)
    sim = RigSimulator(EXAMPLE, truth_perturb=0.10, excitation=excitation,
                       sample_rate_hz=1024.0, seed=4)
    run = sim.synthesize('steady:1200:32s')
    x = run.acceleration[:, 2].astype(float)
    segments = x[:x.size // 4096 * 4096].reshape(-1, 4096) * np.hanning(4096)
    psd = np.mean(np.abs(np.fft.rfft(segments, axis=1)) ** 2, axis=0)
    freqs = np.fft.rfftfreq(4096, 1.0 / 1024.0)
    band = (freqs > 80) & (freqs < 110)
    peak = freqs[band][np.argmax(psd[band])]
    truth = [m.frequency_hz for m in sim._flexible_modes(1200 * RPM)]
    predicted = [m.frequency_hz for m in modes(build_model(sim.config), 1200 * RPM, count=16)]
    assert min(abs(peak - f) for f in truth) < 1.0
    assert min(abs(peak - f) for f in predicted if 80 < f < 110) > 2.5


def test_runs_are_deterministic_with_a_seed():
    """The same seed gives the same samples; another seed other noise."""
    a = RigSimulator(EXAMPLE, seed=7, sample_rate_hz=1024.0).synthesize('steady:2000:2s')
    b = RigSimulator(EXAMPLE, seed=7, sample_rate_hz=1024.0).synthesize('steady:2000:2s')
    c = RigSimulator(EXAMPLE, seed=8, sample_rate_hz=1024.0).synthesize('steady:2000:2s')
    np.testing.assert_array_equal(a.acceleration, b.acceleration)
    assert not np.array_equal(a.acceleration, c.acceleration)


def test_frames_through_the_dbc_give_back_the_signals():
    """Simulated frames assembled by the ingest core return the samples and speeds."""
    sim = RigSimulator(EXAMPLE, sample_rate_hz=4096.0, seed=2)
    run = sim.synthesize('runup:1000:2000:3s')
    codec = RigCodec.from_file(config_path('rig.dbc'), channel_map_for(sim.config))
    frames = run_frames(run, codec, 1000.0, sim.config)
    assembler = BlockAssembler(codec, block_size=4096)
    records = [r for m in frames for r in assembler.feed(m)] + assembler.flush()
    assert assembler.counters.dropped == 0 and assembler.counters.sequence_gaps == 0
    blocks = [r for r in records if isinstance(r, VibrationBlock)]
    assert all(b.channels == run.sensors for b in blocks)
    samples = np.concatenate([b.samples for b in blocks])
    expected = np.clip(run.acceleration[:samples.shape[0]], -163.84, 163.835)
    np.testing.assert_allclose(samples, expected, atol=0.0026)
    assert blocks[1].stamp_ns * 1e-9 == pytest.approx(1000.0 + 4096 / 4096.0, abs=2e-6)
    speeds = [r for r in records if isinstance(r, SpeedSample)]
    t = np.array([s.stamp_ns * 1e-9 - 1000.0 for s in speeds])
    measured = np.array([s.velocity_rad_s[0] for s in speeds])
    np.testing.assert_allclose(measured, run.profile.speed_rad_s(t), atol=0.01 * RPM)


def cli(argv):
    """Run the simulate sub-command with ``argv``; return its exit status."""
    parser = argparse.ArgumentParser()
    simulate_cmd.register(parser.add_subparsers())
    args = parser.parse_args(['simulate'] + argv)
    return args.func(args)


@pytest.mark.slow
def test_cli_writes_a_can_log_and_a_bag_the_sources_read(tmp_path, capsys):
    """The simulate --can-log and --bag options write files the ingest sources replay."""
    common = ['--config', EXAMPLE, '--profile', 'runup:1000:1500:2s', '--sample-rate', '2048']
    assert cli(common + ['--can-log', str(tmp_path / 'run.blf')]) == 0
    assert 'vibration_channels' in capsys.readouterr().out
    frames = list(LogSource(tmp_path / 'run.blf', rate=0.0))
    # 100 Hz tach of the one shaft speed + 31-sample frames of 4 sensors
    assert len(frames) == 2 * 100 + 4 * (2 * 2048 // 31)
    assert cli(common + ['--bag', str(tmp_path / 'bag'), '--bag-storage', 'sqlite3']) == 0
    records = list(BagSource(tmp_path / 'bag', rate=0.0))
    assert {type(r) for r in records} == {SpeedSample, VibrationBlock}
    assert os.path.exists(tmp_path / 'bag' / 'metadata.yaml')


def test_cli_reports_bad_input_without_a_traceback(tmp_path, capsys):
    """A bad profile or perturbation: exit 2 and one line naming the problem."""
    assert cli(['--config', EXAMPLE, '--profile', 'runup:1:2', '--can-log',
                str(tmp_path / 'x.log')]) == 2
    assert 'profile segment' in capsys.readouterr().err
    assert cli(['--config', EXAMPLE, '--profile', 'steady:1000:1s', '--truth-perturb', 'lots',
                '--can-log', str(tmp_path / 'x.log')]) == 2
    assert '--truth-perturb' in capsys.readouterr().err
