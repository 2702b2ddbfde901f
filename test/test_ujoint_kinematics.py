"""Cardan-joint kinematics against closed forms (issue 5: output speed, 2x amplitude, phasing)."""
import math

import numpy as np
import pytest
from rotor_model.errors import RotorModelError
from rotor_model.ujoint import (
    CardanJoint,
    chain_harmonics,
    chain_kinematics,
    cross_moments,
    eq4_coefficients,
    fluctuation_sweep,
    single_joint_amplitude,
    speed_ratio,
)

BETA = math.radians(10.0)


@pytest.mark.parametrize('degrees', [1.0, 5.0, 10.0, 25.0, 40.0])
def test_speed_ratio_between_cos_and_inverse_cos(degrees):
    """Ω_out/Ω_in spans exactly [cos β, 1/cos β] and averages to 1 over a turn."""
    beta = math.radians(degrees)
    theta = np.linspace(0.0, 2.0 * math.pi, 20001)
    _, ratio, _ = chain_kinematics(theta, [CardanJoint(beta, 0.3)])
    assert ratio[1].min() >= math.cos(beta) - 1e-12
    assert ratio[1].max() <= 1.0 / math.cos(beta) + 1e-12
    assert ratio[1].min() == pytest.approx(math.cos(beta), rel=1e-7)
    assert ratio[1].max() == pytest.approx(1.0 / math.cos(beta), rel=1e-7)
    seg = chain_harmonics([CardanJoint(beta, 0.3)])[1]
    assert seg.mean == pytest.approx(1.0, abs=1e-12)


def test_output_angle_is_exact_cardan_relation():
    """Output angle obeys tan α' = tan α / cos β, and the speed is the derivative of the angle."""
    theta = np.linspace(-1.4, 1.4, 2001)
    angle, ratio, _ = chain_kinematics(theta, [CardanJoint(BETA)])
    np.testing.assert_allclose(np.tan(angle[1]), np.tan(theta) / math.cos(BETA), rtol=1e-12)
    np.testing.assert_allclose(np.gradient(angle[1], theta, edge_order=2), ratio[1], atol=2e-6)


def test_two_times_amplitude_at_ten_degrees():
    """Issue value: the 2x amplitude of the speed ratio at β = 10° is 0.015309."""
    seg = chain_harmonics([CardanJoint(BETA)], harmonics=6)[1]
    assert seg.amplitude[0] == pytest.approx(0.015309, abs=5e-7)
    assert single_joint_amplitude(BETA, 2) == pytest.approx(0.015309, abs=5e-7)


def test_every_order_matches_closed_form_series():
    """Orders 2..12: amplitude 2 q^n, q = (1 - cos β)/(1 + cos β); phase moves with the joint."""
    phase = 0.4
    seg = chain_harmonics([CardanJoint(BETA, phase)], harmonics=6)[1]
    closed = np.array([single_joint_amplitude(BETA, int(o)) for o in seg.orders])
    np.testing.assert_allclose(seg.amplitude, closed, rtol=1e-8, atol=1e-16)
    # Maximum speed at drive angle = phase: each order's cosine peaks there.
    np.testing.assert_allclose(np.arctan2(seg.sin, seg.cos)[:4], np.angle(
        np.exp(1j * seg.orders * phase))[:4], atol=1e-7)


@pytest.mark.parametrize('second_angle', [BETA, -BETA], ids=['W', 'Z'])
def test_correct_phasing_cancels_far_segment(second_angle):
    """Equal joint angles in a correctly phased W or Z arrangement: the far shaft is uniform."""
    joints = [CardanJoint(BETA, 0.7), CardanJoint(second_angle, 0.0)]
    middle, far = chain_harmonics(joints, harmonics=4)[1:]
    assert middle.amplitude[0] == pytest.approx(0.015309, abs=5e-7)
    assert np.max(far.amplitude) < 1e-14
    assert far.ratio_max - far.ratio_min < 1e-12


def test_wrong_phasing_doubles_fluctuation():
    """Yokes 90° out of phase: the far shaft moves like one joint with cos β_eq = cos² β."""
    joints = [CardanJoint(BETA), CardanJoint(-BETA, math.pi / 2)]
    far = chain_harmonics(joints, harmonics=4)[2]
    single = single_joint_amplitude(BETA, 2)
    equivalent = single_joint_amplitude(math.acos(math.cos(BETA) ** 2), 2)
    assert far.amplitude[0] == pytest.approx(equivalent, rel=1e-9)
    assert far.amplitude[0] / single == pytest.approx(2.0, rel=0.01)
    assert far.ratio_min == pytest.approx(math.cos(BETA) ** 2, rel=1e-6)


def test_unequal_angles_leave_the_difference():
    """Correctly phased joints of 10° and 6°: the far shaft keeps about 2(q1 - q2) at 2x."""
    joints = [CardanJoint(BETA), CardanJoint(math.radians(6.0))]
    far = chain_harmonics(joints, harmonics=2)[2]
    expected = single_joint_amplitude(BETA, 2) - single_joint_amplitude(math.radians(6.0), 2)
    assert far.amplitude[0] == pytest.approx(expected, rel=0.02)


def test_misalignment_rate_adds_eq4_term():
    """A changing joint angle adds (∂α'/∂β) β̇ / Ω_0 to the speed ratio, zero on average."""
    theta = np.linspace(0.0, math.pi, 4001, endpoint=False)
    still = chain_kinematics(theta, [CardanJoint(BETA)], drive_speed=100.0)[1][1]
    moving = chain_kinematics(theta, [CardanJoint(BETA, misalignment_rate=0.5)],
                              drive_speed=100.0)[1][1]
    step = 1e-6
    da = (chain_kinematics(theta, [CardanJoint(BETA + step)])[0][1]
          - chain_kinematics(theta, [CardanJoint(BETA - step)])[0][1]) / (2 * step)
    np.testing.assert_allclose(moving - still, da * 0.5 / 100.0, atol=1e-10)
    assert abs(np.mean(moving - still)) < 1e-12


def test_sweep_grows_quadratically():
    """Peak-to-peak fluctuation 1/cos β - cos β ≈ β² for small angles, per segment."""
    betas = np.radians([1.0, 2.0, 4.0])
    sweep = fluctuation_sweep([CardanJoint(0.1)], betas)
    np.testing.assert_allclose(sweep[:, 1], 1.0 / np.cos(betas) - np.cos(betas), rtol=1e-6)
    np.testing.assert_allclose(sweep[:, 0], 0.0, atol=1e-15)


def test_bad_angle_is_rejected_with_name():
    """A joint angle beyond the kinematic limit names the joint and the allowed range."""
    with pytest.raises(RotorModelError, match='uj1.*70.*< 60 deg'):
        CardanJoint(math.radians(70.0), name='uj1')


def test_cross_couples_at_the_extreme_positions():
    """Torque T through the joint bends the input by T tan β and the output by T sin β."""
    torque = 100.0
    on_in, on_out = cross_moments(np.array([0.0, math.pi / 2]), BETA, torque)
    assert np.abs(on_in[0]).max() < 1e-12
    assert on_in[1, 0] == pytest.approx(-torque * math.tan(BETA), rel=1e-12)
    assert on_out[0, 0] == pytest.approx(-torque * math.sin(BETA), rel=1e-12)
    assert np.abs(on_out[1]).max() < 1e-12


def test_cross_couple_conserves_power():
    """The output torque of the cross couple is T_in divided by the speed ratio."""
    alpha = np.linspace(0.0, math.pi, 37)
    c, s = math.cos(BETA), math.sin(BETA)
    e1 = np.stack([0 * alpha, np.cos(alpha), np.sin(alpha)], axis=1)
    e2 = np.cross([c, s, 0.0], e1)
    normal = np.cross(e1, e2 / np.linalg.norm(e2, axis=1, keepdims=True))
    t_out = normal @ np.array([c, s, 0.0]) / normal[:, 0]
    np.testing.assert_allclose(t_out, 1.0 / speed_ratio(alpha, BETA), rtol=1e-12)
    on_in, _ = cross_moments(alpha, BETA, 1.0)
    assert np.all(np.isfinite(on_in))


def test_eq4_terms_of_a_z_pair():
    """Eq. 4 per joint: the second joint's f_c,1 undoes the first's, f_0 = 0 (rad/s)."""
    speed = 300.0
    (f0a, fca, fsa), (f0b, fcb, fsb) = eq4_coefficients(
        [CardanJoint(BETA), CardanJoint(-BETA)], speed, harmonics=3)
    assert fca[0] == pytest.approx(speed * 0.015309, rel=1e-4)
    np.testing.assert_allclose(fcb, -fca, atol=1e-12)
    np.testing.assert_allclose([f0a, f0b], 0.0, atol=1e-10)
    np.testing.assert_allclose(np.concatenate([fsa, fsb]), 0.0, atol=1e-12)
