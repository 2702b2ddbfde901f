"""
Complex modes of eq. 11 as a generalized first-order problem (no M⁻¹).

    A x = λ B x,  A = [[0, I], [-K, -C]],  B = [[I, 0], [0, M]],  x = [q, q̇]

Massless DOF are allowed (their infinite eigenvalues are dropped). Small
models use a dense QZ solve; larger ones sparse shift-invert, where
(A − σB)⁻¹B is applied through one sparse LU of K + σC + σ²M.
"""
import numpy as np
from rotor_model.errors import RotorModelError
from rotor_model.results import Mode
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from threadpoolctl import ThreadpoolController

DENSE_LIMIT = 120          # DOF at or below which the dense solver is used
RIGID_TOL = 0.05           # rad/s: |λ| below this is a rigid-body (zero) mode
ZERO_SPEED_RESOLUTION = 1e-3   # rad/s used at 0 rpm so degenerate pairs resolve by whirl
_FAMILY_THRESHOLD = 0.7
_WHIRL_THRESHOLD = 1e-2
OVERDAMPED = 0.99          # ζ at or above this: a non-oscillating root, not a mode
_BLAS = ThreadpoolController()


def _state_matrices(m, c, k):
    n = m.shape[0]
    eye = sp.identity(n, format='csr')
    a = sp.bmat([[None, eye], [-k, -c]], format='csr')
    b = sp.bmat([[eye, None], [None, m]], format='csr')
    return a, b


def _dense_eig(m, c, k):
    a, b = _state_matrices(m, c, k)
    lam, vec = la.eig(a.toarray(), b.toarray())
    keep = np.isfinite(lam)
    return lam[keep], vec[:, keep]


def _sparse_eig(m, c, k, count, sigma):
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
        x1 = lu.solve(-(m @ y2) - cs @ y1)
        return np.concatenate([x1, y1 + sigma * x1])

    op = sla.LinearOperator((2 * n, 2 * n), matvec=apply, dtype=float)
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


def eigen(model, speed=0.0, count=None):
    """
    Raw eigen-solution at reference speed ``speed`` (rad/s).

    Returns (λ (n,), displacement shapes (ndof, n)), unsorted, both members of
    each conjugate pair; dense for small models or ``count=None``.
    """
    m, c, k = model.system(speed)
    n = model.ndof
    # Threaded BLAS only slows these small, latency-bound factorizations (badly so
    # on a loaded 2-core test-cell PC), so the solve runs single-threaded.
    with _BLAS.limit(limits=1, user_api='blas'):
        if count is None or n <= DENSE_LIMIT:
            lam, vec = _dense_eig(m, c, k)
        else:
            lam, vec = _sparse_eig(m, c, k, count, _shift(k, m))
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
    """Forward/backward from the orbit sense of the lateral shaft DOF about +x."""
    if lateral_share < 0.1:
        return 'none'
    nshaft = 6 * model.n_shaft_nodes
    v = shape[0:nshaft:6]
    w = shape[2:nshaft:6]
    sense = np.sum(np.imag(v * np.conj(w)))
    size = np.sum(np.abs(v) ** 2 + np.abs(w) ** 2)
    if size <= 0 or abs(sense) < _WHIRL_THRESHOLD * size:
        return 'none'
    return 'forward' if sense > 0 else 'backward'


def _normalise(shape):
    j = int(np.argmax(np.abs(shape)))
    peak = shape[j]
    return shape / peak if abs(peak) > 0 else shape


def modes(model, speed=0.0, count=None):
    """
    Modes at reference speed ``speed`` (rad/s), sorted by frequency.

    ``count`` limits to the lowest N modes (one per conjugate pair; rigid
    modes included and flagged); ``None`` = all finite modes (dense solve).
    At exactly 0 rad/s the solve uses 1e-3 rad/s so that degenerate lateral
    pairs of axisymmetric rotors separate into forward and backward whirl;
    frequencies change by far less than solver precision matters.
    """
    solve_speed = speed
    if speed == 0.0 and model.G.nnz:
        solve_speed = ZERO_SPEED_RESOLUTION
    lam, vec = eigen(model, solve_speed, count)
    rigid = np.abs(lam) < RIGID_TOL
    # Rotating-frame damping turns overdamped shaft roots into λ ≈ −1/ξ_s + jΩ in the
    # stationary frame: imaginary part at the spin speed, ζ ≈ 1. They are not modes.
    zeta = -np.real(lam) / np.maximum(np.abs(lam), 1e-300)
    oscillating = (np.imag(lam) > 1e-9 * np.abs(lam)) & ~rigid & (zeta < OVERDAMPED)
    order = np.argsort(np.abs(lam[oscillating]))
    chosen = [(lam[i], vec[:, i]) for i in np.flatnonzero(oscillating)[order]]
    rigid_idx = np.flatnonzero(rigid)
    # A rigid DOF gives a pair λ≈0 (a Jordan block); report one mode per pair.
    rigid_idx = rigid_idx[np.argsort(np.abs(lam[rigid_idx]))][: (len(rigid_idx) + 1) // 2]
    result = []
    for i in rigid_idx:
        shape = _normalise(vec[:, i])
        energy = _energy_fractions(model, shape)
        result.append(Mode(0, complex(lam[i]), 0.0, 0.0, 0.0, 'none', 'rigid', True, shape,
                           energy))
    for value, shape in chosen:
        shape = _normalise(shape)
        energy = _energy_fractions(model, shape)
        omega = abs(value.imag)
        zeta = -value.real / abs(value)
        top = max(energy, key=energy.get)
        family = top if energy[top] >= _FAMILY_THRESHOLD else 'coupled'
        result.append(Mode(0, complex(value), omega / (2 * np.pi), float(zeta),
                           float(-2 * np.pi * value.real / omega), _whirl(
                               model, shape, energy['lateral']), family, False, shape, energy))
    if count is not None:
        result = result[:count]
    for i, mode in enumerate(result):
        mode.index = i
    return result


def mac(a, b):
    """Modal assurance criterion matrix between shape sets a (n, p) and b (n, q): (p, q)."""
    num = np.abs(np.conj(a).T @ b) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=0), np.sum(np.abs(b) ** 2, axis=0))
    return num / np.where(den > 0, den, 1.0)
