"""Measured resonances: half-power AF and critical speed against single-DOF closed forms."""
import math

import numpy as np
import pytest
from rotor_model import api684
from rotor_model.results import CriticalSpeed
from rotor_model.studies import load_measured
from rotor_monitor.analysis.order_store import OrderTrackStore, SpeedBins
from rotor_monitor.analysis.order_tracking import OrderTracker
from rotor_monitor.analysis.resonance import (
    half_power,
    identify,
    MeasuredResonance,
    ResonanceConfig,
)
from rotor_monitor.analysis.resonance_pairing import calibration_document, compare
from rotor_monitor.records import SpeedSample, VibrationBlock
import yaml

FS = 2048.0
T0 = 1_700_000_000 * 1_000_000_000
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def unbalance_displacement(rpm, order, critical_rpm, zeta, scale):
    """Return the complex SDOF displacement (m) to an excitation growing with (order speed)^2."""
    r = np.asarray(rpm) / critical_rpm
    return scale * r ** 2 / (1.0 - r ** 2 + 2j * zeta * r)


def swept_store(resonances, low=1000.0, high=5000.0, duration=40.0, noise=0.02, seed=1,
                humps=()):
    """
    Run up then coast down through SDOF resonances; return the OrderTrackStore.

    ``resonances`` list of (order, critical_rpm, zeta, scale m); the signal
    is the quasi-steady acceleration -(order Omega)^2 X e^{j order theta}.
    ``humps`` list of (order, centre_rpm, width_rpm, scale m): a displacement
    bump of constant phase (forced response that is no resonance).
    """
    t = np.arange(int(duration * FS)) / FS
    half = 0.5 * duration
    rpm = np.where(t < half, low + (high - low) * t / half,
                   high - (high - low) * (t - half) / half)
    omega = rpm / RPM_PER_RAD_S
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) / FS)])
    x = np.random.default_rng(seed).normal(0.0, noise, t.size)
    for order, critical, zeta, scale in resonances:
        disp = unbalance_displacement(rpm, order, critical, zeta, scale)
        x += np.real(-(order * omega) ** 2 * disp * np.exp(1j * order * theta))
    for order, centre, width, scale in humps:
        disp = scale * np.exp(-0.5 * ((rpm - centre) / width) ** 2)
        x += np.real(-(order * omega) ** 2 * disp * np.exp(1j * order * theta))
    tracker = OrderTracker([0.5, 1.0, 1.5, 2.0])
    store = OrderTrackStore(tracker.orders, ('acc',), SpeedBins(100.0, 10000.0, 0.25))
    speed_step = int(FS * 0.01)
    block = 512
    for start in range(0, t.size, block):
        for k in range(start, min(start + block, t.size), speed_step):
            for p in tracker.on_speed(SpeedSample(T0 + int(round(t[k] * 1e9)), ('engine',),
                                                  np.array([omega[k]]),
                                                  np.array([theta[k] % (2 * math.pi)]))).points:
                store.add(p)
        for p in tracker.on_vibration(VibrationBlock(
                T0 + int(round(t[start] * 1e9)), FS, ('acc',),
                x[start:start + block, None].astype(np.float32))).points:
            store.add(p)
    return store


@pytest.mark.parametrize('zeta', [0.01, 0.03, 0.06])
def test_half_power_on_closed_form_bode(zeta):
    """Half-power AF and peak speed of an SDOF unbalance Bode curve within 2 %."""
    rpm = np.linspace(2000.0, 4000.0, 1201)
    amplitude = np.abs(unbalance_displacement(rpm, 1.0, 3000.0, zeta, 1e-5))
    hp = half_power(rpm, amplitude, int(np.argmax(amplitude)))
    assert hp.method == 'half-power'
    assert hp.af == pytest.approx(api684.amplification_factor(zeta), rel=0.02)
    assert hp.rpm == pytest.approx(3000.0, rel=0.02)


def test_one_sided_when_the_run_ends_inside_the_band():
    """A run that stops above the peak but before half power gives a one-sided AF."""
    rpm = np.linspace(2500.0, 3030.0, 600)
    amplitude = np.abs(unbalance_displacement(rpm, 1.0, 3000.0, 0.03, 1e-5))
    hp = half_power(rpm, amplitude, int(np.argmax(amplitude)))
    assert hp.method == 'one-sided'
    assert hp.af == pytest.approx(1 / 0.06, rel=0.05)


def test_swept_resonances_speed_and_af_within_2_percent():
    """Run-up and coast-down through a 1x and a 2x resonance: N_c and AF within 2 %."""
    truth = [(1.0, 3000.0, 0.04, 1e-5), (2.0, 1800.0, 0.025, 5e-6)]
    found = identify(swept_store(truth))
    assert [(r.order, round(r.rpm, -2)) for r in found] == [(2.0, 1800.0), (1.0, 3000.0)]
    for r, (order, critical, zeta, _) in zip(found, truth[::-1]):
        assert set(r.passes) == {'run-up', 'coast-down'}
        assert r.rpm == pytest.approx(critical, rel=0.02)
        assert r.frequency_hz == pytest.approx(order * critical / 60.0, rel=0.02)
        assert r.amplification_factor == pytest.approx(1.0 / (2.0 * zeta), rel=0.02)
        assert r.method == 'half-power'
        # Phase swings by ~90 deg between the half-power points of an SDOF.
        assert 60.0 < r.phase_change_deg < 120.0


def test_noise_only_tracks_give_no_resonance():
    """Orders that carry only noise report nothing."""
    assert identify(swept_store([], noise=0.05)) == []


def critical(rpm, order, mode, af=10.0):
    """Return a predicted CriticalSpeed record with an API 684 margin against 1500-6000 rpm."""
    return CriticalSpeed(rpm, order, mode, order * rpm / 60.0, 'lateral', 'forward',
                         1 / (2 * af), af, api684.required_margin_pct(af, rpm, 1500.0, 6000.0),
                         api684.actual_margin_pct(rpm, 1500.0, 6000.0))


def measured(rpm, order, af):
    """Return a MeasuredResonance at ``rpm`` on ``order``."""
    return MeasuredResonance(order, rpm, order * rpm / 60.0, af, 1e-5, 'acc', 'half-power')


def test_compare_pairs_by_order_and_reports_errors_and_margins():
    """Pairing by order, model error sign, API 684 margins of the measured critical."""
    predicted = [critical(1200.0, 1.0, 1), critical(1300.0, 2.0, 2), critical(8000.0, 1.0, 3),
                 critical(4000.0, 1.0, 4)]
    meas = [measured(1250.0, 1.0, 8.0), measured(1310.0, 2.0, 12.0), measured(2500.0, 1.5, 5.0)]
    rows, unpaired = compare(meas, predicted, (1500.0, 6000.0), (1000.0, 6000.0),
                             time_at_speed=lambda lo, hi: hi - lo)
    first = rows[0]
    assert first.status == 'matched' and first.measured is meas[0]
    assert first.error_pct == pytest.approx(100 * (1200.0 - 1250.0) / 1250.0)
    assert first.required_margin_pct == pytest.approx(
        api684.required_margin_pct(8.0, 1250.0, 1500.0, 6000.0))
    assert first.actual_margin_pct == pytest.approx(100 * (1500.0 - 1250.0) / 1500.0)
    assert first.margin_ok
    band = 1250.0 * 2 * first.required_margin_pct / 100.0
    assert first.time_within_margin_s == pytest.approx(band)
    assert rows[1].measured is meas[1] and rows[1].error_pct == pytest.approx(-10 / 13.1)
    assert rows[2].status == 'not reached'
    assert rows[3].status == 'not observed'
    assert unpaired == [meas[2]]
    doc = rows[0].as_dict()
    assert doc['measured_rpm'] == 1250.0 and doc['margin_ok'] is True


def test_calibration_document_reads_back_in_rotor_model(tmp_path):
    """
    The --calibrate-out document is what rotor-model calibrate --measured reads.

    Only paired resonances are fitted, one entry per predicted mode with its
    model_hz (so calibrate pairs it with that mode); the rest are listed as
    unmatched with their nearest prediction.
    """
    meas = [measured(1250.0, 1.0, 8.0), measured(2500.0, 0.5, 8.0), measured(3000.0, 2.0, 5.0),
            measured(3120.0, 1.0, 6.0)]
    body = critical(3100.0, 2.0, 5)
    body.family = 'body'
    one = critical(3150.0, 1.0, 6)   # a 1x crossing of mode 6 at 52.5 Hz
    rows, _ = compare(meas, [body, one], (1500.0, 6000.0), (1000.0, 6000.0))
    doc = calibration_document(meas, rows, rig='test rig')
    path = tmp_path / 'measured.yaml'
    path.write_text(yaml.safe_dump(doc))
    modes, speed = load_measured(str(path))
    assert [m.frequency_hz for m in modes] == pytest.approx([52.0, 100.0])
    assert [m.model_hz for m in modes] == pytest.approx([52.5, 2 * 3100.0 / 60.0])
    assert modes[1].family == 'body'
    assert speed * RPM_PER_RAD_S == pytest.approx(0.5 * (3000.0 + 3120.0))
    # 1250 rpm 1x and 2500 rpm 0.5x: no prediction of their order nearby -> never fitted.
    assert sorted(u['rpm'] for u in doc['unmatched']) == [1250.0, 2500.0]
    assert all(u['reason'] for u in doc['unmatched'])


def test_compare_needs_the_tolerance_and_the_same_order():
    """
    A resonance 15 % from a critical of its order is not that critical (H7, issue 13.7).

    Before, a 1x critical predicted at 4493 rpm was 'matched' to a 1x
    resonance at 5300 rpm (-15.2 %) within the old 20 % search. Now it is
    unmatched with its nearest prediction, the critical is 'not observed',
    and a 2x resonance never pairs with a 1x critical.
    """
    predicted = [critical(4493.0, 1.0, 3), critical(6400.0, 1.0, 4)]
    meas = [measured(5300.0, 1.0, 11.0), measured(4480.0, 2.0, 11.0)]
    rows, unpaired = compare(meas, predicted, (1500.0, 4000.0), (500.0, 6000.0))
    assert [r.status for r in rows] == ['not observed', 'not reached']
    assert unpaired == meas
    lost = unpaired[0]
    assert lost.nearest is predicted[0] and lost.nearest_error_pct == pytest.approx(
        100 * (4493.0 / 5300.0 - 1))
    assert 'tolerance' in lost.unmatched_reason
    assert 'same order' in unpaired[1].unmatched_reason
    record = lost.as_dict()
    assert record['nearest_predicted']['rpm'] == 4493.0 and record['unmatched_reason']
    # Within the tolerance and of the same order it pairs.
    rows, unpaired = compare([measured(4550.0, 1.0, 11.0)], predicted, (1500.0, 4000.0),
                             (500.0, 6000.0))
    assert rows[0].status == 'matched' and unpaired == []


def test_resonance_at_another_orders_paired_speed_is_its_leakage():
    """
    A 1x peak at the speed of a paired 4x resonance, with no 1x critical near, is leakage.

    In a simulated SmEARF run-up the 4x resonance of mode 4 (1342 rpm) also
    peaks the 1x track at 1357 rpm (22.6 Hz, where no mode is): it is said to
    be that resonance's leakage, not left unexplained; a 1x peak elsewhere is.
    """
    predicted = [critical(1342.0, 4.0, 4), critical(3040.0, 1.0, 1)]
    meas = [measured(1349.0, 4.0, 11.0), measured(1357.0, 1.0, 60.0),
            measured(2000.0, 1.0, 30.0)]
    rows, unpaired = compare(meas, predicted, (1500.0, 4000.0), (500.0, 6000.0))
    assert rows[0].status == 'matched' and rows[0].measured is meas[0]
    assert unpaired == [meas[2]]
    assert meas[1].unmatched_reason.startswith('leakage of the 4x resonance at 1349 rpm')
    assert 'tolerance' in meas[2].unmatched_reason


def test_a_hump_whose_phase_does_not_turn_is_not_a_resonance():
    """A 2X bump of constant phase is dropped (tach phase); the 1X SDOF resonance is kept."""
    store = swept_store([(1.0, 2000.0, 0.03, 2e-4)], humps=[(2.0, 3000.0, 60.0, 2e-4)])
    without_check = identify(store, ResonanceConfig(min_phase_change_deg=0.0))
    assert any(r.order == 2.0 and abs(r.rpm - 3000.0) < 60.0 for r in without_check)
    found = identify(store)
    assert [(r.order, round(r.rpm, -2)) for r in found] == [(1.0, 2000.0)]
    assert found[0].phase_change_deg > 60.0
