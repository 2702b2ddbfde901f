"""
Complex modes of eq. 11 as a generalized first-order problem (no M⁻¹).

    A x = λ B x,  A = [[0, I], [-K, -C]],  B = [[I, 0], [0, M]],  x = [q, q̇]

Every size is solved in shift-invert form, μ = 1/(λ − σ), the eigenvalues of
(A − σB)⁻¹B, applied through one sparse LU of K + σC + σ²M: densely for small
models (or when every mode is asked for), by ARPACK for large ones. The low
modes are the largest μ, so both paths resolve them to the same relative
precision however stiff the supports are (a plain QZ of (A, B) loses them
once a support is ~1e16 times stiffer than the shaft). Massless DOF give
μ = 0 (infinite λ) and are dropped.

Degenerate pairs (two roots within :data:`PAIR_TOL`, e.g. the lateral pair of
an axisymmetric rotor at 0 rpm) come out of any eigen-solver as an arbitrary
mixture; :func:`modes` replaces each by a canonical basis — backward and
forward circular whirl when the pair moves the shaft laterally, the y and z
planes otherwise — so labels and shapes do not depend on CPU or BLAS.
"""
from typing import Any, Optional, Sequence, TYPE_CHECKING

import numpy as np
from rotor_model.api684 import UNDAMPED
from rotor_model.errors import RotorModelError
from rotor_model.results import Mode
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from threadpoolctl import ThreadpoolController

if TYPE_CHECKING:
    from rotor_model.assembly import RotorModel

DENSE_LIMIT = 120          # DOF at or below which the inverted operator is solved densely
RIGID_TOL = 0.05           # rad/s: |λ| below this is a rigid-body (zero) mode
PAIR_TOL = 1e-6            # |Δλ|/|λ| below which two roots are one degenerate pair
# A link (a spring between two moving DOF) this many times stiffer than the median DOF
# leaves the rest of the structure ~16 - 10 = 6 significant digits in the factorization
# (a 1e18 N*m/rad coupling next to 5e6 N*m/rad shaft DOF already splits a degenerate pair).
# Grounded supports of any stiffness are harmless: the LU pivots them out (rigid support).
STIFFNESS_RANGE = 1e10
ORDERING = ('by damped natural frequency (the Hz column), ascending; rigid modes first; '
            'the backward member of a degenerate pair before the forward one')
PAIR_BAND = 0.05           # two lateral modes within this relative gap may be one pair ...
PAIR_MAC = 0.95            # ... when their orbit-size profiles agree to this MAC
LATERAL_SHARE = 0.1        # lateral energy fraction from which a mode moves the shafts
_FAMILY_THRESHOLD = 0.7
_WHIRL_THRESHOLD = 1e-2
_PEAK_TIE = 1e-6           # entries within this of the largest modulus tie; the first wins
OVERDAMPED = 0.99          # ζ at or above this: a non-oscillating root, not a mode
_BLAS = ThreadpoolController()


def _inverse_operator(m, c, k, sigma):
    """
    Return apply(Y) = (A − σB)⁻¹ B Y for Y of shape (2n,) or (2n, p).

    Raises RotorModelError when K + σC + σ²M is singular (an unconnected DOF).
    """
    n = m.shape[0]
    dyn = (k + sigma * c + sigma * sigma * m).tocsc()
    try:
        lu = sla.splu(dyn)
    except RuntimeError:
        raise RotorModelError('the dynamic stiffness at the eigen-solver shift is singular; '
                              'check for unconnected DOF') from None
    cs = (c + sigma * m).tocsr()

    def apply(y):
        y1, y2 = y[:n], y[n:]
        x1 = lu.solve(np.asarray(-(m @ y2) - cs @ y1))
        return np.concatenate([x1, y1 + sigma * x1])
    return apply


def _dense_eig(m, c, k, sigma):
    n = m.shape[0]
    mu, vec = la.eig(_inverse_operator(m, c, k, sigma)(np.eye(2 * n)))
    keep = np.abs(mu) > 1e-13 * np.max(np.abs(mu))
    return sigma + 1.0 / mu[keep], vec[:, keep]


def _sparse_eig(m, c, k, count, sigma):
    n = m.shape[0]
    op = sla.LinearOperator((2 * n, 2 * n), matvec=_inverse_operator(m, c, k, sigma),
                            dtype=float)
    nev = min(2 * count + 6, 2 * n - 2)
    ncv = min(2 * n - 1, max(2 * nev + 1, 40))
    v0 = np.random.default_rng(0).standard_normal(2 * n)
    mu, vec = sla.eigs(op, k=nev, which='LM', ncv=ncv, v0=v0, tol=1e-12)
    return sigma + 1.0 / mu, vec


def _shift(k, m):
    """Real shift below the spectrum: −(a small fraction of the lowest stiffness/mass ratio)."""
    kd = np.abs(k.diagonal())
    md = np.abs(m.diagonal())
    ratio = kd[md > 0] / md[md > 0]
    ratio = ratio[ratio > 0]
    scale = np.sqrt(np.min(ratio)) if ratio.size else 1.0
    return -max(1e-2, 1e-3 * scale)


def conditioning_warnings(model: 'RotorModel') -> list[str]:
    """
    One line per DOF whose stiffness defeats double precision (empty when none does).

    Named: a DOF whose diagonal stiffness exceeds :data:`STIFFNESS_RANGE` × the
    median of its kind (translations N/m, rotations N·m/rad) and that is held
    mostly by a link to another DOF (|K_ij| > K_ii / 2), not by the ground.
    """
    k = model.K.tocsr()
    diag = np.abs(k.diagonal())
    names = model.dofs.names
    rotation = np.array([n.rsplit(':', 1)[-1].startswith('r') for n in names])
    off = abs(k - sp.diags(k.diagonal())).max(axis=1)
    off = np.asarray(off.todense()).ravel()
    lines = []
    for kind, sel in (('translational', ~rotation), ('rotational', rotation)):
        positive = diag[sel & (diag > 0)]
        if not positive.size:
            continue
        typical = float(np.median(positive))
        for i in np.flatnonzero(sel & (diag > STIFFNESS_RANGE * typical) & (off > diag / 2)):
            lines.append(f'{names[i]}: a link of stiffness {diag[i]:.3g} is '
                         f'{diag[i] / typical:.1e} x the median {kind} DOF ({typical:.3g}); '
                         f'above {STIFFNESS_RANGE:.0e} x the modes keep fewer than 6 digits; '
                         'a link 1e6 x stiffer than its neighbours is already rigid, use that')
    return lines


def blas_single_thread() -> Any:
    """
    Return a context manager that runs BLAS on one thread inside it.

    Threaded BLAS only slows the small, latency-bound products and
    factorizations of these models (a 240-DOF MAC matrix takes ~20x longer on
    two threads of a loaded 2-core test-cell PC than on one).
    """
    return _BLAS.limit(limits=1, user_api='blas')


def eigen(model: 'RotorModel', speed: float = 0.0,
          count: Optional[int] = None) -> tuple[np.ndarray, np.ndarray]:
    """
    Raw eigen-solution at reference speed ``speed`` (rad/s).

    Returns (λ (n,), displacement shapes (ndof, n)), unsorted, both members of
    each conjugate pair; dense for small models or ``count=None``.
    """
    m, c, k = model.system(speed)
    n = model.ndof
    sigma = _shift(k, m)
    with blas_single_thread():
        if count is None or n <= DENSE_LIMIT:
            lam, vec = _dense_eig(m, c, k, sigma)
        else:
            lam, vec = _sparse_eig(m, c, k, count, sigma)
    return lam, vec[:n, :]


def _energy_fractions(model, shape):
    """Kinetic + strain energy share of each DOF family (dict family -> fraction)."""
    mx = model.M @ shape
    kx = model.K @ shape
    kinetic = np.real(np.conj(shape) * mx)
    strain = np.real(np.conj(shape) * kx)
    tk, ts = kinetic.sum(), strain.sum()
    per_dof = (kinetic / tk if tk > 0 else 0.0) + (strain / ts if ts > 0 else 0.0)
    families = ('lateral', 'torsional', 'axial', 'body')
    total = {f: max(0.0, float(per_dof[model.family_of_dof == f].sum())) for f in families}
    norm = sum(total.values()) or 1.0
    return {f: v / norm for f, v in total.items()}


def _whirl(model, shape, lateral_share):
    """
    Forward/backward from the orbit sense of the lateral shaft DOF about +x.

    ``lateral_share``: energy fraction of the shafts' lateral motion and of the bodies
    that carry them (an engine block whirling on its mounts whirls its crank, report fig. 18).
    """
    if lateral_share < 0.1:
        return 'none'
    v_idx, w_idx = _lateral_dofs(model)
    v, w = shape[v_idx], shape[w_idx]
    sense = np.sum(np.imag(v * np.conj(w)))
    size = np.sum(np.abs(v) ** 2 + np.abs(w) ** 2)
    if size <= 0 or abs(sense) < _WHIRL_THRESHOLD * size:
        return 'none'
    return 'forward' if sense > 0 else 'backward'


def _normalise(shape):
    """Scale to unit peak: the first entry within :data:`_PEAK_TIE` of the largest modulus = 1."""
    size = np.abs(shape)
    top = size.max() if size.size else 0.0
    if top <= 0:
        return shape
    return shape / shape[int(np.argmax(size >= (1.0 - _PEAK_TIE) * top))]


def _lateral_dofs(model):
    """Return the indices (v, w) of the shaft translations y and z, node by node."""
    nshaft = 6 * model.n_shaft_nodes
    return np.arange(0, nshaft, 6), np.arange(2, nshaft, 6)


def canonical_pair(model: 'RotorModel', shapes: np.ndarray) -> np.ndarray:
    """
    Canonical basis (ndof, k) of a degenerate eigenspace spanned by ``shapes`` (ndof, k).

    The basis is a property of the subspace, not of the vectors a solver
    happened to return: the stationary combinations of the shaft's whirl
    sense Σ Im(v w̄) / Σ(|v|² + |w|²) (backward first, then forward circular
    whirl), or, for a pair with no shaft lateral motion, of the y-direction
    share (z plane first, then y plane).
    """
    v_idx, w_idx = _lateral_dofs(model)
    uv, uw = shapes[v_idx], shapes[w_idx]
    gram = np.conj(shapes).T @ shapes
    lateral = np.conj(uv).T @ uv + np.conj(uw).T @ uw
    if np.linalg.eigvalsh(lateral)[0] > 1e-3 * np.linalg.eigvalsh(gram)[-1]:
        cross = np.conj(uw).T @ uv
        form, norm = (cross - np.conj(cross).T) / 2j, lateral
    else:
        y = np.array([n.endswith(':y') for n in model.dofs.names])
        form, norm = np.conj(shapes[y]).T @ shapes[y], gram
    _, mix = la.eigh((form + np.conj(form).T) / 2, (norm + np.conj(norm).T) / 2)
    return shapes @ mix


def _pairs(lam):
    """Split root indices (sorted by |λ|) into runs closer than :data:`PAIR_TOL`."""
    groups = []
    for i in range(len(lam)):
        if groups and abs(lam[i] - lam[groups[-1][-1]]) <= PAIR_TOL * abs(lam[i]):
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def _mode(model, value, shape):
    shape = _normalise(shape)
    energy = _energy_fractions(model, shape)
    omega = abs(value.imag)
    zeta = -value.real / abs(value)
    if abs(zeta) < UNDAMPED:   # below solver precision: an undamped mode, shown as 0
        zeta, value = 0.0, complex(0.0, value.imag)
    top = max(energy, key=energy.get)
    family = top if energy[top] >= _FAMILY_THRESHOLD else 'coupled'
    whirl = _whirl(model, shape, energy['lateral'] + energy['body'])
    return Mode(0, complex(value), omega / (2 * np.pi), float(zeta),
                float(-2 * np.pi * value.real / omega) + 0.0,   # never -0.0
                whirl, family, False, shape, energy)


def modes(model: 'RotorModel', speed: float = 0.0, count: Optional[int] = None) -> list[Mode]:
    """
    Modes at reference speed ``speed`` (rad/s), ordered as :data:`ORDERING` says.

    ``count`` limits to the lowest N modes (one per conjugate pair; rigid
    modes included and flagged); ``None`` = all finite modes (dense solve).
    Roots closer than :data:`PAIR_TOL` (the lateral pairs of an axisymmetric
    rotor at 0 rpm) get the canonical basis of :func:`canonical_pair` and
    their mean eigenvalue, so every member is forward or backward whirl and
    the result is the same on any CPU/BLAS.
    """
    lam, vec = eigen(model, speed, count)
    rigid = np.abs(lam) < RIGID_TOL
    # Rotating-frame damping turns overdamped shaft roots into λ ≈ −1/ξ_s + jΩ in the
    # stationary frame: imaginary part at the spin speed, ζ ≈ 1. They are not modes.
    zeta = -np.real(lam) / np.maximum(np.abs(lam), 1e-300)
    oscillating = np.flatnonzero((np.imag(lam) > 1e-9 * np.abs(lam)) & ~rigid
                                 & (zeta < OVERDAMPED))
    oscillating = oscillating[np.argsort(np.abs(lam[oscillating]), kind='stable')]
    rigid_idx = np.flatnonzero(rigid)
    # A rigid DOF gives a pair λ≈0 (a Jordan block); report one mode per pair.
    rigid_idx = rigid_idx[np.argsort(np.abs(lam[rigid_idx]))][: (len(rigid_idx) + 1) // 2]
    result = []
    for i in rigid_idx:
        shape = _normalise(vec[:, i])
        result.append(Mode(0, complex(lam[i]), 0.0, 0.0, 0.0, 'none', 'rigid', True, shape,
                           _energy_fractions(model, shape)))
    elastic = []
    for group in _pairs(lam[oscillating]):
        idx = oscillating[group]
        if len(idx) == 1:
            elastic.append(_mode(model, lam[idx[0]], vec[:, idx[0]]))
            continue
        value = complex(np.mean(lam[idx]))
        elastic += [_mode(model, value, shape) for shape in canonical_pair(model, vec[:, idx]).T]
    elastic.sort(key=lambda mode: mode.frequency_hz)   # stable: a pair keeps its order
    result += elastic
    if count is not None:
        result = result[:count]
    for number, mode in enumerate(result):
        mode.index = number
    return result


def orbit_profile(model: 'RotorModel', mode: Mode) -> np.ndarray:
    """Orbit size √(|v|² + |w|²) at each shaft node (n_shaft_nodes,): the same for any plane."""
    v_idx, w_idx = _lateral_dofs(model)
    shape = np.asarray(mode.shape)
    return np.hypot(np.abs(shape[v_idx]), np.abs(shape[w_idx]))


def same_physical_mode(model: 'RotorModel', a: Mode, b: Mode) -> bool:
    """
    Return True when Modes ``a`` and ``b`` are the two members (planes, whirls) of one pair.

    Both move the shafts laterally (energy fraction >= :data:`LATERAL_SHARE`),
    lie within :data:`PAIR_BAND` in frequency and have orbit-size profiles
    (:func:`orbit_profile`) agreeing to :data:`PAIR_MAC`.
    """
    if a.is_rigid or b.is_rigid or min(a.energy.get('lateral', 0.0),
                                       b.energy.get('lateral', 0.0)) < LATERAL_SHARE:
        return False
    if abs(b.frequency_hz - a.frequency_hz) > PAIR_BAND * max(a.frequency_hz, b.frequency_hz):
        return False
    pa, pb = orbit_profile(model, a), orbit_profile(model, b)
    return float(mac(pa[:, None], pb[:, None])[0, 0]) >= PAIR_MAC


def physical_modes(model: 'RotorModel', found: Sequence[Mode]) -> list[list[Mode]]:
    """Group a frequency-sorted Mode list into physical modes: [[a], [b, b_partner], ...]."""
    groups: list[list[Mode]] = []
    for mode in found:
        if groups and len(groups[-1]) == 1 and same_physical_mode(model, groups[-1][0], mode):
            groups[-1].append(mode)
        else:
            groups.append([mode])
    return groups


def mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion matrix between shape sets a (n, p) and b (n, q): (p, q)."""
    num = np.abs(np.conj(a).T @ b) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=0), np.sum(np.abs(b) ** 2, axis=0))
    return num / np.where(den > 0, den, 1.0)
