"""
Misaligned U-joints in the FE model: the periodic system of eq. 5, reduced to modes.

Kinematics. Starting at the reference shaft (constant speed Ω_0), every
``model: ujoint`` coupling met along the coupling graph is a Cardan joint
(rotor_model.ujoint); each shaft s gets its speed ratio ρ_s(t) = Ω_s/(r_s Ω_0)
(r_s its nominal ``speed_ratio``), periodic with period π/Ω_0.

Vibration coordinates. The torsion DOF φ of a node on shaft s is its angle
about the kinematic rotation. A rigid joint ties φ_out = h'(t) φ_in (h' the
joint's instantaneous speed ratio), so the vibration is written as
φ = ρ_s(t) r: q = T(t) r with T diagonal, ρ_s on the rx DOF of shaft s and 1
elsewhere. The joint twist becomes ρ_out (r_out - r_in), so a stiff joint
gives no spurious periodic stiffness in a truncated modal basis. Projecting
M q̈ + C q̇ + K q = F with Tᵀ gives (eq. 5, linearised about the kinematics)

    T M T r̈ + (T C T + 2 T M Ṫ + Ω_0 ρ G) ṙ + (T K T + T C Ṫ + T M T̈ + Ω_0 ρ K_rd) r = T F

with the U-joint torsion spring k_t and damper c_t replaced by
k_t ρ_out² + c_t ρ_out ρ̇_out (stiffness) and c_t ρ_out² (damping) on the
twist. T M T = M_0 + M_s sin 2Ω_0 t + M_c cos 2Ω_0 t + ... is eq. 5's
periodic inertia. The force has the kinematic inertia torque -M θ̈_kin
(F_s,n, F_c,n at 2nΩ_0), the secondary couples of a transmitted torque
(F_0 and 2nΩ_0, lateral), and unbalance at 1×Ω_0 (F_imb). Supports and
couplings resist only the vibration, never the kinematic rotation. Shaft
spin acceleration acting on tilts (Ip Ω̇) is neglected (second order in β).

Reduction. r = Φ η with Φ the lowest undamped modes of (K, M) at zero
misalignment; rigid-body modes are left out (the reference speed is held by
the speed controller). The periodic coefficient series are sampled over one
period and Fourier-analysed once per misalignment; each speed then only
scales precomputed matrices by powers of Ω_0.
"""
from dataclasses import dataclass, field
import math
from typing import Callable, Iterable, Optional, Sequence, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.campbell import mechanisms
from rotor_model.errors import RotorModelError
from rotor_model.floquet import floquet, FloquetResult
from rotor_model.forced import unbalance_force
from rotor_model.harmonic_balance import fourier_series, harmonic_balance, PeriodicSystem
from rotor_model.modal import modes, RIGID_TOL
from rotor_model.ujoint import CardanJoint, chain_kinematics, cross_moments, joint_reference_angles
import scipy.linalg as la
import scipy.sparse.linalg as sla

if TYPE_CHECKING:
    from rotor_model.assembly import RotorModel

UJOINT_MODEL = 'ujoint'
DENSE_LIMIT = 1500        # DOF up to which the modal basis uses a dense eigen-solve
UNSTABLE_TOL = 1e-6       # spectral radius above 1 + this counts as parametric instability


@dataclass
class JointLink:
    """
    One U-joint as met walking away from the reference shaft.

    ``input_dof``/``output_dof``: global rx DOF of the joint's upstream and
    downstream station; ``joint`` its :class:`CardanJoint`; ``path``: the
    joints from the reference up to and including this one.
    """

    name: str
    input_shaft: str
    output_shaft: str
    input_dof: int
    output_dof: int
    input_station: str
    output_station: str
    joint: CardanJoint
    path: tuple


@dataclass
class DrivelineKinematics:
    """
    Kinematic tree of a rig: reference shaft, U-joints, joint path of every shaft.

    ``paths`` maps shaft name -> tuple of CardanJoint from the reference.
    """

    reference: str
    joints: list
    paths: dict

    def with_misalignment(self, misalignment: float) -> 'DrivelineKinematics':
        """Copy with every joint at angle ``misalignment`` (rad), keeping signs and phases."""
        def scaled(j: CardanJoint) -> CardanJoint:
            return CardanJoint(math.copysign(misalignment, j.misalignment or 1.0), j.phase,
                               j.misalignment_rate, j.name)
        mapping = {id(j.joint): scaled(j.joint) for j in self.joints}
        joints = [JointLink(j.name, j.input_shaft, j.output_shaft, j.input_dof, j.output_dof,
                            j.input_station, j.output_station, mapping[id(j.joint)],
                            tuple(mapping[id(p)] for p in j.path)) for j in self.joints]
        paths = {s: tuple(mapping[id(p)] for p in path) for s, path in self.paths.items()}
        return DrivelineKinematics(self.reference, joints, paths)

    def ratios(self, drive_angle: ArrayLike) -> tuple[dict[str, np.ndarray],
                                                      dict[str, np.ndarray]]:
        """
        Speed ratio ρ_s and dρ_s/dθ_0 of every shaft at drive angles θ_0 (n_t,).

        Returns two dicts shaft -> (n_t,) arrays (dimensionless, 1/rad).
        """
        ratio, slope = {}, {}
        for shaft, path in self.paths.items():
            _, r, a = chain_kinematics(drive_angle, list(path))
            ratio[shaft], slope[shaft] = r[-1], a[-1]
        return ratio, slope


def driveline_kinematics(model: 'RotorModel',
                         reference: Optional[str] = None) -> DrivelineKinematics:
    """
    Walk the coupling graph of ``model`` from the ``reference`` shaft (default: first shaft).

    Returns :class:`DrivelineKinematics`. Raises :class:`RotorModelError` for
    a U-joint on a shaft whose speed_ratio is not 1 (its 2× would not be a
    drive order of the right phase) or for a closed loop of couplings through a U-joint.
    """
    cfg = model.config
    if not cfg.shafts:
        raise RotorModelError('U-joint analysis needs at least one shaft')
    names = [s.name for s in cfg.shafts]
    reference = reference or names[0]
    if reference not in names:
        raise RotorModelError(f'reference shaft {reference!r} is not a shaft; shafts: {names}')
    edges = {n: [] for n in names}
    for i, cp in enumerate(cfg.couplings):
        ends = [(model.node_shaft[model.node_of(s, f'couplings[{i}].between[{k}]')], s)
                for k, s in enumerate(cp.between)]
        edges[ends[0][0]].append((i, ends[0][1], ends[1]))
        edges[ends[1][0]].append((i, ends[1][1], ends[0]))
    paths: dict[str, tuple[CardanJoint, ...]] = {reference: ()}
    joints, queue = [], [reference]
    used = set()
    while queue:
        shaft = queue.pop(0)
        for i, here, (other, there) in edges[shaft]:
            if i in used:
                continue
            used.add(i)
            cp = cfg.couplings[i]
            path = paths[shaft]
            if cp.model == UJOINT_MODEL:
                ratio = cfg.shaft(shaft).speed_ratio
                if abs(ratio - 1.0) > 1e-12:
                    raise RotorModelError(
                        f'couplings[{i}] ({cp.name}): U-joint on shaft {shaft!r} with '
                        f'speed_ratio {ratio:g}; U-joints must sit on shafts turning with the '
                        'reference shaft (speed_ratio 1)')
                joint = CardanJoint(cp.misalignment_angle, cp.phase, 0.0, cp.name)
                path = path + (joint,)
                joints.append(JointLink(cp.name, shaft, other, model.dof(here, 'rx'),
                                        model.dof(there, 'rx'), here, there, joint, path))
            if other in paths:
                if len(paths[other]) != len(path) or any(
                        a is not b for a, b in zip(paths[other], path)):
                    raise RotorModelError(
                        f'couplings[{i}] ({cp.name}): shaft {other!r} is reached by two '
                        'coupling paths with different U-joints; closed loops are not allowed')
                continue
            paths[other] = path
            queue.append(other)
    for name in names:
        paths.setdefault(name, ())
    return DrivelineKinematics(reference, joints, paths)


@dataclass
class ModalBasis:
    """Real undamped elastic modes: ``shapes`` (ndof, m) mass-normalised, ``omega`` (m,) rad/s."""

    shapes: np.ndarray
    omega: np.ndarray


def modal_basis(model: 'RotorModel', count: int = 30,
                max_frequency_hz: Optional[float] = None) -> ModalBasis:
    """
    Lowest ``count`` elastic modes of (K, M) at standstill, rigid modes dropped.

    ``max_frequency_hz`` additionally drops modes above it. Dense solve up
    to :data:`DENSE_LIMIT` DOF, sparse shift-invert above.
    """
    if count < 1:
        raise RotorModelError(f'modal basis: count {count} must be >= 1')
    m, k = model.M.tocsc(), model.K.tocsc()
    n = model.ndof
    if n <= DENSE_LIMIT:
        try:
            w2, phi = la.eigh(k.toarray(), m.toarray())
        except la.LinAlgError:
            raise RotorModelError('modal basis: the mass matrix is not positive definite '
                                  '(a DOF without mass)') from None
    else:
        nev = min(n - 2, count + 12)
        w2, phi = sla.eigsh(k, k=nev, M=m, sigma=-1.0, which='LM')
    order = np.argsort(w2)
    w2, phi = w2[order], phi[:, order]
    omega = np.sqrt(np.clip(w2, 0.0, None))
    keep = omega >= RIGID_TOL
    if max_frequency_hz is not None:
        keep &= omega <= 2 * math.pi * max_frequency_hz
    idx = np.flatnonzero(keep)[:count]
    if idx.size == 0:
        raise RotorModelError('modal basis: no elastic mode in the requested range')
    return ModalBasis(phi[:, idx], omega[idx])


def _row_shaft(model):
    """Shaft name of each DOF row ('' for bodies), (ndof,)."""
    names = np.array([''] * model.ndof, dtype=object)
    for node, shaft in enumerate(model.node_shaft):
        names[6 * node:6 * node + 6] = shaft
    return names


@dataclass
class UJointModel:
    """
    Reduced eq. 5 of one rig at one misalignment, ready for any speed.

    Series are dicts harmonic k of Ω_0 -> (cos, sin) over the modal
    coordinates η (m,): ``mass``; ``damping`` = ``damping0`` + Ω_0·``damping1``;
    ``stiffness`` = ``stiffness0`` + Ω_0·``stiffness1`` + Ω_0²·``stiffness2``;
    ``force`` = ``force0`` + Ω_0²·``force2`` (+ unbalance ∝ Ω_0² at k = 1).
    ``ratio_series``: shaft -> series of ρ_s (to map r back to q).
    """

    model: 'RotorModel'
    kinematics: DrivelineKinematics
    basis: ModalBasis
    harmonics: int
    mass: dict
    damping0: dict
    damping1: dict
    stiffness0: dict
    stiffness1: dict
    stiffness2: dict
    force0: dict
    force2: dict
    unbalance: np.ndarray
    ratio_series: dict
    dof_ratio_shaft: np.ndarray = field(repr=False)

    def system(self, speed: float) -> PeriodicSystem:
        """Return the PeriodicSystem (base ω = Ω_0 = ``speed`` rad/s) over the modal coords."""
        if not speed > 0:
            raise RotorModelError(f'U-joint analysis speed {speed} rad/s must be positive')

        def combine(*terms):
            out = {}
            for factor, series in terms:
                for k, (c, s) in series.items():
                    c0, s0 = out.get(k, (0.0, 0.0))
                    out[k] = (c0 + factor * c, s0 + factor * s)
            return out
        force = combine((1.0, self.force0), (speed ** 2, self.force2))
        if np.any(self.unbalance):
            c0, s0 = force.get(1, (0.0, 0.0))
            phasor = speed ** 2 * self.unbalance
            force[1] = (c0 + phasor.real, s0 - phasor.imag)
        return PeriodicSystem(
            speed, self.mass, combine((1.0, self.damping0), (speed, self.damping1)),
            combine((1.0, self.stiffness0), (speed, self.stiffness1),
                    (speed ** 2, self.stiffness2)), force)

    def floquet_steps(self, speed: float) -> int:
        """
        Return the default Magnus steps per period π/Ω_0 at ``speed`` (rad/s).

        Four per cycle of the highest basis mode, at least 48: the
        exponential is exact for the constant part, so only the periodic
        part's coupling to fast modes sets the step.
        """
        cycles = self.basis.omega.max() / (2.0 * speed)
        return max(48, int(math.ceil(4.0 * cycles)))

    def floquet(self, speed: float, steps: Optional[int] = None,
                method: str = 'magnus') -> FloquetResult:
        """Floquet analysis over one coefficient period π/Ω_0; returns FloquetResult."""
        system = self.system(speed)
        steps = self.floquet_steps(speed) if steps is None else steps
        return floquet(system.state_matrix, system.coefficient_period, steps, method)

    def response(self, speed: float, harmonics: Optional[int] = None,
                 dofs: Optional[ArrayLike] = None,
                 samples: Optional[int] = None) -> tuple[np.ndarray, np.ndarray]:
        """
        Steady state by harmonic balance, mapped back to the physical DOF.

        ``harmonics`` of Ω_0 kept (default 2·n_h + 1); ``dofs`` global DOF
        indices (default all). Returns (t (n_s,), q (n_s, n_dofs)) over one
        revolution 2π/Ω_0, SI (m, rad), q = T(t) Φ η(t).
        """
        n_keep = 2 * self.harmonics + 1 if harmonics is None else harmonics
        result = harmonic_balance(self.system(speed), n_keep)
        dofs = np.arange(self.model.ndof) if dofs is None else np.asarray(dofs)
        samples = samples or max(64, 8 * n_keep)
        t = np.arange(samples) * (2 * math.pi / speed / samples)
        eta = result.at(t)
        q = eta @ self.basis.shapes[dofs].T
        scale = np.ones((samples, len(dofs)))
        for j, d in enumerate(dofs):
            shaft = self.dof_ratio_shaft[d]
            if shaft:
                scale[:, j] = _evaluate_series(self.ratio_series[shaft], speed * t)
        return t, q * scale

    def total_speed(self, speed: float, dofs: ArrayLike, harmonics: Optional[int] = None,
                    samples: Optional[int] = None) -> tuple[np.ndarray, np.ndarray]:
        """
        Absolute spin speed (rad/s) of rx DOFs: kinematic r_s Ω_0 ρ_s(t) plus vibration φ̇.

        ``dofs`` global rx DOF indices (n_d,). Returns (t (n_s,), Ω (n_s, n_d))
        over one revolution; φ̇ by spectral differentiation of the response.
        """
        dofs = np.asarray(dofs)
        t, q = self.response(speed, harmonics, dofs, samples)
        spectrum = np.fft.rfft(q, axis=0)
        k = np.arange(spectrum.shape[0])[:, None]
        rate = np.fft.irfft(1j * k * speed * spectrum, n=q.shape[0], axis=0)
        ratio = {s.name: s.speed_ratio for s in self.model.config.shafts}
        for j, d in enumerate(dofs):
            shaft = self.dof_ratio_shaft[d]
            if not shaft:
                raise RotorModelError(f'DOF {self.model.dofs.names[d]!r} is not a shaft '
                                      'torsion DOF (rx)')
            rate[:, j] += ratio[shaft] * speed * _evaluate_series(self.ratio_series[shaft],
                                                                  speed * t)
        return t, rate


def _evaluate_series(series, phase):
    """Evaluate a scalar series {k: (cos, sin)} at angles k·``phase``."""
    out = np.zeros_like(phase)
    for k, (c, s) in series.items():
        out += c * np.cos(k * phase) + s * np.sin(k * phase)
    return out


def _to_drive_orders(series, harmonics):
    """Series in harmonics of 2Ω_0 -> series in harmonics of Ω_0 (k -> 2k), 0..n_h."""
    return {2 * k: series[k] for k in range(harmonics + 1)}


def build_ujoint_model(model: 'RotorModel', basis: Optional[ModalBasis] = None,
                       harmonics: int = 4, torque: float = 0.0,
                       unbalance: Iterable[tuple[str, float, float]] = (),
                       reference: Optional[str] = None,
                       kinematics: Optional[DrivelineKinematics] = None,
                       samples: int = 64) -> UJointModel:
    """
    Assemble the reduced periodic system of eq. 5 for ``model`` (a RotorModel).

    ``basis`` a :class:`ModalBasis` (default :func:`modal_basis`);
    ``harmonics`` n_h: coefficient/force orders 2, 4, ..., 2·n_h kept;
    ``torque`` N·m carried from the reference shaft through the joints
    (power-conserving, for the secondary couples); ``unbalance`` iterable of
    (station, m·e kg·m, phase rad) on shafts with speed_ratio 1;
    ``kinematics`` overrides :func:`driveline_kinematics` (e.g. another
    misalignment); ``samples`` per period π/Ω_0 for the Fourier analysis.
    """
    if harmonics < 1 or samples <= 2 * harmonics:
        raise RotorModelError(f'harmonics {harmonics} must be >= 1 and below samples/2 '
                              f'({samples // 2})')
    basis = basis or modal_basis(model)
    kin = kinematics or driveline_kinematics(model, reference)
    phi = basis.shapes
    ndof, n_modes = phi.shape
    theta = np.arange(samples) * (math.pi / samples)
    ratio, slope = kin.ratios(theta)
    ratio_series = {s: fourier_series(r, harmonics) for s, r in ratio.items()}
    curvature = {s: _second_derivative(ratio_series[s], theta) for s in ratio}
    row_shaft = _row_shaft(model)
    is_rx = np.array([name.endswith(':rx') for name in model.dofs.names])
    dof_ratio_shaft = np.where(is_rx & (row_shaft != ''), row_shaft, '')
    speed_ratio = {s.name: s.speed_ratio for s in model.config.shafts}

    m = model.M.tocsr()
    c_base, k_base = model.C.tolil(copy=True), model.K.tolil(copy=True)
    joint_terms = []
    for j in kin.joints:
        i, o = j.input_dof, j.output_dof
        kt, ct = -model.K[i, o], -model.C[i, o]
        for mat, value in ((k_base, kt), (c_base, ct)):
            mat[i, i] -= value
            mat[o, o] -= value
            mat[i, o] += value
            mat[o, i] += value
        joint_terms.append((j, kt, ct, phi[o] - phi[i]))
    c_base, k_base = c_base.tocsr(), k_base.tocsr()
    g, krd = model.G.tocsr(), model.Krd.tocsr()

    shape2 = (samples, n_modes, n_modes)
    mass, d0, d1 = np.zeros(shape2), np.zeros(shape2), np.zeros(shape2)
    k0, k1, k2 = np.zeros(shape2), np.zeros(shape2), np.zeros(shape2)
    f0, f2 = np.zeros((samples, n_modes)), np.zeros((samples, n_modes))
    zero = np.zeros(ndof)
    for n in range(samples):
        tau, tau1, tau2 = np.ones(ndof), zero.copy(), zero.copy()
        spin = np.ones(ndof)
        for s in ratio:
            rows = row_shaft == s
            spin[rows] = ratio[s][n]
            sel = rows & is_rx
            tau[sel], tau1[sel], tau2[sel] = ratio[s][n], slope[s][n], curvature[s][n]
        tp, tp1, tp2 = tau[:, None] * phi, tau1[:, None] * phi, tau2[:, None] * phi
        m_tp = m @ tp
        mass[n] = tp.T @ m_tp
        d0[n] = tp.T @ (c_base @ tp)
        d1[n] = 2.0 * (m_tp.T @ tp1) + tp.T @ (spin[:, None] * (g @ tp))
        k0[n] = tp.T @ (k_base @ tp)
        k1[n] = tp.T @ (c_base @ tp1) + tp.T @ (spin[:, None] * (krd @ tp))
        k2[n] = m_tp.T @ tp2
        # Kinematic angular acceleration per Ω_0² of every rx DOF: r_s dρ_s/dθ_0.
        accel = np.zeros(ndof)
        for s in ratio:
            sel = (row_shaft == s) & is_rx
            accel[sel] = speed_ratio[s] * slope[s][n]
        f2[n] = -tp.T @ (m @ accel)
        for j, kt, ct, dphi in joint_terms:
            rho_o = ratio[j.output_shaft][n]
            outer = np.outer(dphi, dphi)
            k0[n] += kt * rho_o ** 2 * outer
            d0[n] += ct * rho_o ** 2 * outer
            k1[n] += ct * rho_o * slope[j.output_shaft][n] * outer
    if torque:
        f0 = _torque_couples(model, kin, theta, ratio, torque, phi)
    unbalance_modal = np.zeros(n_modes, dtype=complex)
    for station, me, phase in unbalance:
        shaft = model.node_shaft[model.node_of(station, 'unbalance')]
        if abs(speed_ratio[shaft] - 1.0) > 1e-12:
            raise RotorModelError(f'unbalance at {station}: shaft {shaft!r} turns at '
                                  f'{speed_ratio[shaft]:g} x reference; the U-joint analysis '
                                  'takes unbalance on speed_ratio 1 shafts only')
        unbalance_modal += phi.T @ unbalance_force(model, station, me, phase, 1.0)
    mass_k, d0_k, d1_k, k0_k, k1_k, k2_k, f0_k, f2_k = (
        _to_drive_orders(fourier_series(a, harmonics), harmonics)
        for a in (mass, d0, d1, k0, k1, k2, f0, f2))
    return UJointModel(
        model=model, kinematics=kin, basis=basis, harmonics=harmonics, mass=mass_k,
        damping0=d0_k, damping1=d1_k, stiffness0=k0_k, stiffness1=k1_k, stiffness2=k2_k,
        force0=f0_k, force2=f2_k, unbalance=unbalance_modal,
        ratio_series={s: _to_drive_orders(v, harmonics) for s, v in ratio_series.items()},
        dof_ratio_shaft=dof_ratio_shaft)


def _second_derivative(series, theta):
    """d²/dθ² of a series in harmonics of 2θ, sampled at ``theta``."""
    out = np.zeros_like(theta)
    for k, (c, s) in series.items():
        w = 2.0 * k
        out -= w * w * (c * np.cos(w * theta) + s * np.sin(w * theta))
    return out


def _torque_couples(model, kin, theta, ratio, torque, phi):
    """Modal force samples (n_s, m) of the joints' secondary couples (rz, ry DOF)."""
    force = np.zeros((theta.size, model.ndof))
    psi = {}
    for j in kin.joints:
        path = list(j.path)
        psi[j.name] = joint_reference_angles(path)[-1]
        angles, _, _ = chain_kinematics(theta, path[:-1])
        alpha = angles[-1] - psi[j.name]
        t_in = torque / ratio[j.input_shaft]
        on_in, on_out = cross_moments(alpha, j.joint.misalignment, t_in)
        for station, couple in ((j.input_station, on_in), (j.output_station, on_out)):
            force[:, model.dof(station, 'ry')] += couple[:, 0]
            force[:, model.dof(station, 'rz')] += couple[:, 1]
    return force @ phi


@dataclass
class StabilityMap:
    """
    Floquet stability over speed × misalignment.

    ``speeds_rpm`` (n_v,), ``misalignment_deg`` (n_b,), ``spectral_radius``
    and ``growth_rate`` (1/s) (n_b, n_v); ``ranges``: per misalignment a list
    of (rpm_low, rpm_high) unstable intervals (grid resolution);
    ``aligned_radius`` (n_v,) the spectral radius at zero misalignment, where
    the system is time-invariant: above 1 there the rig is unstable with no
    parametric excitation at all (rotating damping, cross-coupled bearings).
    """

    speeds_rpm: np.ndarray
    misalignment_deg: np.ndarray
    spectral_radius: np.ndarray
    growth_rate: np.ndarray
    ranges: list
    aligned_radius: np.ndarray

    @property
    def unstable(self) -> np.ndarray:
        """Return (n_b, n_v) booleans, True where parametric or aligned instability grows."""
        return self.spectral_radius > 1.0 + UNSTABLE_TOL

    @property
    def aligned_unstable(self) -> np.ndarray:
        """Boolean (n_v,): unstable at zero misalignment (not a parametric effect)."""
        return self.aligned_radius > 1.0 + UNSTABLE_TOL


def unstable_ranges(speeds_rpm: Sequence[float] | np.ndarray,
                    unstable: Sequence[bool] | np.ndarray) -> list[tuple[float, float]]:
    """Contiguous unstable intervals (rpm_low, rpm_high) of a boolean row over ``speeds_rpm``."""
    ranges, start = [], None
    for i, flag in enumerate(unstable):
        if flag and start is None:
            start = i
        if start is not None and (not flag or i == len(unstable) - 1):
            end = i if flag else i - 1
            ranges.append((float(speeds_rpm[start]), float(speeds_rpm[end])))
            start = None
    return ranges


def stability_map(model: 'RotorModel', misalignments: ArrayLike, speeds: ArrayLike,
                  basis: Optional[ModalBasis] = None, harmonics: int = 3,
                  reference: Optional[str] = None,
                  progress: Optional[Callable[[int, int], object]] = None) -> StabilityMap:
    """
    Spectral radius of the monodromy matrix over ``misalignments`` (rad) × ``speeds`` (rad/s).

    All U-joints take each misalignment (keeping sign and phase).
    ``progress`` optional callable(i, n). Returns :class:`StabilityMap`.
    """
    basis = basis or modal_basis(model)
    kin = driveline_kinematics(model, reference)
    if not kin.joints:
        raise RotorModelError('no U-joint (model: ujoint) in the config: nothing to analyse')
    speeds = np.asarray(speeds, dtype=float)
    angles = np.asarray(misalignments, dtype=float)
    zero = np.flatnonzero(angles == 0.0)
    # The zero-misalignment row separates parametric regions from the rig's own instability.
    rows = angles if zero.size else np.r_[angles, 0.0]
    radius = np.zeros((rows.size, speeds.size))
    growth = np.zeros_like(radius)
    total, done = radius.size, 0
    for a, beta in enumerate(rows):
        reduced = build_ujoint_model(model, basis, harmonics, kinematics=kin.with_misalignment(
            float(beta)))
        for v, speed in enumerate(speeds):
            result = reduced.floquet(float(speed))
            radius[a, v], growth[a, v] = result.spectral_radius, result.growth_rate
            done += 1
            if progress:
                progress(done, total)
    aligned = radius[zero[0] if zero.size else -1].copy()
    radius, growth = radius[:angles.size], growth[:angles.size]
    rpm = speeds * 60.0 / (2 * math.pi)
    unstable = radius > 1.0 + UNSTABLE_TOL
    return StabilityMap(rpm, np.degrees(angles), radius, growth,
                        [unstable_ranges(rpm, row) for row in unstable], aligned)


@dataclass
class UnstableRegion:
    """
    One unstable speed interval of a :class:`StabilityMap` row, with what causes it.

    ``kind`` 'aligned' (unstable at zero misalignment too: the time-invariant
    rig's own instability, ``mechanism`` from :func:`rotor_model.campbell.mechanisms`)
    or 'parametric' (created by the misalignment, ``mechanism`` 'Floquet
    (parametric)', ``candidates`` from :func:`resonance_candidates`). ``mode``
    for 'aligned': {frequency_hz, damping_ratio, family, whirl} of the least
    damped mode of the full model at ``mode_rpm``, the region's fastest-growing speed.
    """

    misalignment_deg: float
    rpm_low: float
    rpm_high: float
    kind: str
    mechanism: str
    candidates: list
    mode: dict
    mode_rpm: float

    def as_dict(self) -> dict:
        """Return the JSON record of the ``ujoint-stability`` contract."""
        return {'misalignment_deg': self.misalignment_deg, 'rpm_low': self.rpm_low,
                'rpm_high': self.rpm_high, 'kind': self.kind, 'mechanism': self.mechanism,
                'candidates': self.candidates, 'mode': self.mode, 'mode_rpm': self.mode_rpm}

    def label(self) -> str:
        """One line: the mode and the mechanism, in the field's words."""
        if self.kind == 'aligned':
            m = self.mode
            return (f'already unstable at 0 deg: {m["family"]} {m["whirl"]} mode '
                    f'{m["frequency_hz"]:.2f} Hz (zeta {m["damping_ratio"]:.2e} at '
                    f'{self.mode_rpm:.0f} rpm), {self.mechanism}')
        best = self.candidates[0]
        i, j = best['modes']
        return (f'parametric (Floquet) {best["order"]:g}X k={best["k"]}: modes {i},{j} '
                f'({self.mode["frequency_hz"]:.2f} Hz) at {best["speed_rpm"]:.0f} rpm')


def classify_regions(model: 'RotorModel', basis: ModalBasis,
                     chart: StabilityMap) -> list[UnstableRegion]:
    """
    Every unstable interval of ``chart`` split into 'aligned' and 'parametric' parts.

    A speed unstable at zero misalignment (``chart.aligned_unstable``) is the
    rig's own instability, whatever the joint angle; the rest of an unstable
    interval is parametric. ``model`` the RotorModel, ``basis`` the
    :class:`ModalBasis` of the chart. Returns :class:`UnstableRegion` list,
    by misalignment then speed.
    """
    rpm = chart.speeds_rpm
    aligned = chart.aligned_unstable
    found, mode_at = [], {}
    for a, beta in enumerate(chart.misalignment_deg):
        row = chart.unstable[a]
        for kind, mask in (('aligned', row & aligned), ('parametric', row & ~aligned)):
            for low, high in unstable_ranges(rpm, mask):
                inside = (rpm >= low) & (rpm <= high)
                worst = float(rpm[inside][np.argmax(chart.growth_rate[a][inside])])
                if kind == 'aligned':
                    if worst not in mode_at:
                        mode_at[worst] = _least_damped(modes(model, worst * math.pi / 30.0))
                    found.append(UnstableRegion(float(beta), low, high, kind,
                                                mechanisms(model), [], mode_at[worst], worst))
                else:
                    candidates = resonance_candidates(basis, 0.5 * (low + high))
                    i, j = candidates[0]['modes']
                    pair = {'frequency_hz': float(basis.omega[[i, j]].mean() / (2 * math.pi))}
                    found.append(UnstableRegion(float(beta), low, high, kind,
                                                'Floquet (parametric)', candidates, pair, worst))
    return found


def _least_damped(found: list) -> dict:
    """{frequency_hz, damping_ratio, family, whirl} of the elastic mode with the lowest ζ."""
    elastic = [m for m in found if not m.is_rigid]
    if not elastic:
        raise RotorModelError('stability labelling: the model has no elastic mode')
    m = min(elastic, key=lambda mode: mode.damping_ratio)
    return {'frequency_hz': m.frequency_hz, 'damping_ratio': m.damping_ratio,
            'family': m.family, 'whirl': m.whirl}


def resonance_candidates(basis: ModalBasis, speed_rpm: float, orders: Sequence[float] = (2, 4),
                         count: int = 3) -> list[dict]:
    """
    Parametric resonance conditions nearest to ``speed_rpm``, best first.

    A coefficient harmonic at order·Ω_0 destabilises near order·Ω_0 =
    (ω_i + ω_j)/k (k = 1, 2; i = j principal, i ≠ j combination). Returns
    up to ``count`` dicts {order, k, modes (i, j), speed_rpm}.
    """
    omega = basis.omega
    found = []
    for order in orders:
        for k in (1, 2):
            for i in range(omega.size):
                for j in range(i, omega.size):
                    rpm = (omega[i] + omega[j]) / (k * order) * 60.0 / (2 * math.pi)
                    found.append({'order': order, 'k': k, 'modes': (i, j), 'speed_rpm': rpm})
    found.sort(key=lambda c: abs(c['speed_rpm'] - speed_rpm))
    return found[:count]


def torsional_criticals(model: 'RotorModel', basis: Optional[ModalBasis] = None,
                        orders: Sequence[float] = (2, 4), threshold: float = 0.7) -> list[dict]:
    """
    Speeds (rpm) where a torsional mode's frequency equals order·Ω_0, at standstill frequencies.

    A mode is torsional when at least ``threshold`` of its kinetic energy is
    in rx DOF. Returns a list of dicts {order, mode, frequency_hz, rpm}.
    For the speed-dependent intersections use rotor_model.campbell (its
    default orders add 2× and 4× when U-joints exist).
    """
    basis = basis or modal_basis(model)
    is_rx = np.array([name.endswith(':rx') for name in model.dofs.names])
    m = model.M
    out = []
    for i in range(basis.omega.size):
        shape = basis.shapes[:, i]
        kinetic = shape * (m @ shape)
        if kinetic[is_rx].sum() < threshold * kinetic.sum():
            continue
        f = basis.omega[i] / (2 * math.pi)
        out += [{'order': float(o), 'mode': i, 'frequency_hz': f, 'rpm': 60.0 * f / o}
                for o in orders]
    out.sort(key=lambda c: c['rpm'])
    return out
