"""
Exact Cardan (Hooke, U-) joint kinematics, single and chained (report eq. 4).

One joint with joint angle (misalignment) β turns its input-shaft angle α
into the output-shaft angle α' with

    tan α' = tan α / cos β,        Ω_out / Ω_in = cos β / (1 - sin²β cos²α),

α measured from the position where the input-yoke pin axis lies in the plane
of the joint angle (output speed at its maximum 1/cos β there, at its minimum
cos β a quarter turn later). The speed ratio has the exact Fourier series
1 + 2 Σ_n q^n cos 2nα with q = (1 - cos β) / (1 + cos β).

Phasing of a chain (``CardanJoint.phase``): for the first joint, the angle of
the drive shaft (segment 0) at t = 0 measured from that yoke-in-plane
position, so the speed maximum comes at drive angle ``phase``. For every
later joint, the phase relative to the joint before it: the angle between
its input yoke and the upstream joint's output yoke on the shaft that joins
them, minus the angle between the two joints' planes. ``phase = 0`` is the
correct phasing (in-phase yokes, coplanar Z or W arrangement) for which two
equal joint angles cancel; ``phase = 90°`` is the worst (fluctuations add).

Segment 0 turns at constant speed (the reference, Ω_0); segment i is the
shaft after joint i-1. Speed ratios are Ω_i(t) / Ω_0; harmonics are orders of
the drive speed (order 2 is twice shaft speed), i.e. eq. 4 with
f_0 = mean - 1 and f_c, f_s the cos/sin coefficients of each order.
"""
from dataclasses import dataclass
import math
from typing import Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.errors import RotorModelError

# Joint angles at or beyond this lock the joint (1/cos β diverges); real joints stop far below.
MAX_MISALIGNMENT = math.radians(60.0)


@dataclass(frozen=True)
class CardanJoint:
    """
    One U-joint of a chain.

    ``misalignment`` is the joint angle β (rad, |β| < 60°); ``phase`` (rad)
    follows the module docstring's convention; ``misalignment_rate`` dβ/dt
    (rad/s) is the θ̇ of eq. 4 (0 for a fixed misalignment).
    """

    misalignment: float
    phase: float = 0.0
    misalignment_rate: float = 0.0
    name: str = ''

    def __post_init__(self) -> None:
        """Reject joint angles the kinematics cannot represent."""
        if not np.isfinite(self.misalignment) or abs(self.misalignment) >= MAX_MISALIGNMENT:
            raise RotorModelError(
                f'U-joint {self.name or "(unnamed)"}: misalignment_angle '
                f'{math.degrees(self.misalignment):.6g} deg is outside the allowed '
                f'|angle| < {math.degrees(MAX_MISALIGNMENT):.0f} deg')
        if not np.isfinite(self.phase):
            raise RotorModelError(f'U-joint {self.name or "(unnamed)"}: phase {self.phase} '
                                  'must be a finite angle')


@dataclass
class SegmentHarmonics:
    """
    Fourier expansion of one segment's speed ratio Ω_i / Ω_0 (eq. 4).

    ``orders`` (n_h,) are drive-speed orders 2, 4, ..., 2·n_h; ``cos`` and
    ``sin`` (n_h,) the coefficients so that
    Ω_i/Ω_0 = mean + Σ cos_k cos(order_k Ω_0 t) + sin_k sin(order_k Ω_0 t).
    """

    segment: int
    mean: float
    orders: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    ratio_min: float
    ratio_max: float

    @property
    def amplitude(self) -> np.ndarray:
        """Amplitude of each order, sqrt(cos² + sin²), (n_h,)."""
        return np.hypot(self.cos, self.sin)


def single_joint_amplitude(misalignment: float, order: int) -> float:
    """
    Closed-form amplitude of drive order ``order`` (2, 4, ...) of one joint's speed ratio.

    Returns 2 q^(order/2) with q = (1 - cos β)/(1 + cos β); dimensionless.
    """
    if order % 2:
        raise RotorModelError(f'order {order}: a Cardan joint has even orders only (2, 4, ...)')
    c = math.cos(misalignment)
    return 2.0 * ((1.0 - c) / (1.0 + c)) ** (order // 2)


def output_angle(alpha: ArrayLike, misalignment: float) -> np.ndarray:
    """
    Output angle α' (rad) of one joint for input angle α (rad, array), continuous in α.

    α and α' are measured from the joint's own yoke-in-plane position.
    """
    alpha = np.asarray(alpha, dtype=float)
    c = math.cos(misalignment)
    s, co = np.sin(alpha), np.cos(alpha)
    # tan(α' - α) has a positive denominator for |β| < 90°, so atan2 never jumps.
    return alpha + np.arctan2(s * co * (1.0 - c), c * co * co + s * s)


def speed_ratio(alpha: ArrayLike, misalignment: float) -> np.ndarray:
    """Instantaneous Ω_out/Ω_in = dα'/dα of one joint (array like ``alpha``)."""
    c = math.cos(misalignment)
    return c / (1.0 - (1.0 - c * c) * np.cos(alpha) ** 2)


def speed_ratio_slope(alpha: ArrayLike, misalignment: float) -> np.ndarray:
    """d(Ω_out/Ω_in)/dα (1/rad) of one joint, for the kinematic accelerations."""
    c = math.cos(misalignment)
    s2 = 1.0 - c * c
    denominator = 1.0 - s2 * np.cos(alpha) ** 2
    return -c * s2 * np.sin(2.0 * np.asarray(alpha)) / denominator ** 2


def misalignment_sensitivity(alpha: ArrayLike, misalignment: float) -> np.ndarray:
    """∂α'/∂β (rad/rad) of one joint: the output angle's response to a changing joint angle."""
    c, s = math.cos(misalignment), math.sin(misalignment)
    sa, ca = np.sin(alpha), np.cos(alpha)
    return s * sa * ca / (sa * sa + c * c * ca * ca)


def joint_reference_angles(joints: Sequence[CardanJoint]) -> np.ndarray:
    """
    Each joint's yoke-in-plane angle ψ_i (rad) in its input shaft's angle, (n_joints,).

    Implements the relative phase convention of the module docstring: the
    output yoke of joint i lies 90° from its input yoke, so correct phasing
    puts ψ_{i+1} a quarter turn after ψ_i.
    """
    psi = np.empty(len(joints))
    for i, joint in enumerate(joints):
        psi[i] = joint.phase if i == 0 else psi[i - 1] + 0.5 * math.pi + joint.phase
    return psi


def chain_kinematics(drive_angle: ArrayLike, joints: Sequence[CardanJoint],
                     drive_speed: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Angles, speed ratios and accelerations of every segment of a joint chain.

    ``drive_angle`` (n_t,) is segment 0's angle θ_0 = Ω_0 t (rad) at constant
    ``drive_speed`` Ω_0 (rad/s). Returns ``(angle, ratio, acceleration)``, each
    (n_joints + 1, n_t): θ_i (rad), Ω_i/Ω_0, and dΩ_i/dt (rad/s²). Segment i
    angles coincide with segment i-1 at the joint's max/min speed positions.
    """
    theta = np.atleast_1d(np.asarray(drive_angle, dtype=float))
    psi = joint_reference_angles(joints)
    n = len(joints) + 1
    angle = np.empty((n, theta.size))
    ratio = np.empty_like(angle)
    acceleration = np.empty_like(angle)
    angle[0], ratio[0], acceleration[0] = theta, 1.0, 0.0
    for i, joint in enumerate(joints):
        alpha = angle[i] - psi[i]
        local = speed_ratio(alpha, joint.misalignment)
        slope = speed_ratio_slope(alpha, joint.misalignment)
        angle[i + 1] = psi[i] + output_angle(alpha, joint.misalignment)
        rate_term = misalignment_sensitivity(alpha, joint.misalignment) * joint.misalignment_rate
        ratio[i + 1] = ratio[i] * local + rate_term / drive_speed
        # d/dt (Ω_i h'(α)) = Ω̇_i h' + Ω_i² h''; β̇ taken constant over the period.
        acceleration[i + 1] = (acceleration[i] * local
                               + (ratio[i] * drive_speed) ** 2 * slope)
    return angle, ratio, acceleration


def chain_harmonics(joints: Sequence[CardanJoint], harmonics: int = 4,
                    samples: Optional[int] = None) -> list[SegmentHarmonics]:
    """
    Fourier expansion (eq. 4) of every segment's speed ratio, to any order.

    ``harmonics`` n_h gives orders 2, 4, ..., 2·n_h. The ratios are periodic
    in the drive angle with period π, sampled at ``samples`` points (default
    enough for machine precision of the requested orders). Returns a list of
    :class:`SegmentHarmonics`, one per segment (n_joints + 1).
    """
    if harmonics < 1:
        raise RotorModelError(f'harmonics {harmonics}: need at least 1 (order 2)')
    samples = samples or max(2048, 8 * harmonics)
    theta = np.arange(samples) * (math.pi / samples)
    _, ratio, _ = chain_kinematics(theta, joints)
    spectrum = np.fft.rfft(ratio, axis=1) / samples
    orders = 2.0 * np.arange(1, harmonics + 1)
    result = []
    for i, row in enumerate(spectrum):
        coeff = row[1:harmonics + 1]
        result.append(SegmentHarmonics(
            segment=i, mean=float(row[0].real), orders=orders,
            cos=2.0 * coeff.real, sin=-2.0 * coeff.imag,
            ratio_min=float(ratio[i].min()), ratio_max=float(ratio[i].max())))
    return result


def eq4_coefficients(joints: Sequence[CardanJoint], drive_speed: float,
                     harmonics: int = 4) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """
    Return f_0, f_c, f_s of eq. 4 for every joint: Ω_{i+1} - Ω_i in rad/s.

    Ω_{i+1} = Ω_i + f_0 + Σ_n f_c,n cos(2nΩ_0 t) + f_s,n sin(2nΩ_0 t) at
    constant drive speed Ω_0 = ``drive_speed`` (rad/s). Returns a list (one
    per joint) of (f_0 float, f_c (n_h,), f_s (n_h,)).
    """
    segments = chain_harmonics(joints, harmonics)
    return [(drive_speed * (b.mean - a.mean), drive_speed * (b.cos - a.cos),
             drive_speed * (b.sin - a.sin)) for a, b in zip(segments[:-1], segments[1:])]


def fluctuation_sweep(joints: Sequence[CardanJoint],
                      misalignments: Union[Sequence[float], np.ndarray]) -> np.ndarray:
    """
    Peak-to-peak speed fluctuation (Ω_max - Ω_min)/Ω_0 of every segment vs a common joint angle.

    Every joint of ``joints`` is given the joint angle of each entry of
    ``misalignments`` (rad, (n_b,)) keeping its sign and phase. Returns
    (n_b, n_joints + 1).
    """
    out = np.empty((len(misalignments), len(joints) + 1))
    for k, beta in enumerate(misalignments):
        scaled = [CardanJoint(math.copysign(beta, j.misalignment or 1.0), j.phase, 0.0, j.name)
                  for j in joints]
        for seg in chain_harmonics(scaled, harmonics=1):
            out[k, seg.segment] = seg.ratio_max - seg.ratio_min
    return out


def cross_moments(alpha: ArrayLike, misalignment: float,
                  input_torque: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """
    Secondary (bending) couples a torque-carrying joint puts on its two shafts.

    The cross can only pass a moment along its normal n = e1 × e2 (e1, e2 the
    pin axes), so the torque T_in about the input axis comes with the
    couple T_in·n/(n·a) whose part across each shaft bends it (T tan β on
    the input, T sin β on the output at the extreme positions). The joint
    angle lies in the rig x-y plane (output axis turned about +z). ``alpha``
    (n_t,) input angle from the yoke-in-plane position (rad),
    ``input_torque`` (n_t,) or scalar N·m. Returns ``(on_input, on_output)``,
    each (n_t, 2): moment components about the rig y and z axes (N·m).
    """
    alpha = np.atleast_1d(np.asarray(alpha, dtype=float))
    torque = np.broadcast_to(np.asarray(input_torque, dtype=float), alpha.shape)
    c, s = math.cos(misalignment), math.sin(misalignment)
    e1 = np.stack([np.zeros_like(alpha), np.cos(alpha), np.sin(alpha)], axis=1)
    b = np.array([c, s, 0.0])
    e2 = np.cross(b, e1)
    e2 /= np.linalg.norm(e2, axis=1, keepdims=True)
    normal = np.cross(e1, e2)
    couple = (torque / normal[:, 0])[:, None] * normal
    on_input = -couple[:, 1:]
    output_y = np.array([-s, c, 0.0])
    on_output = np.stack([couple @ output_y, couple[:, 2]], axis=1)
    return on_input, on_output
