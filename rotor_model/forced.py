"""
Steady-state forced harmonic response of the driveline (report eq. 3).

Complex convention used throughout: a harmonic quantity is
``a(t) = Re(â · exp(iωt))`` with ω > 0 the excitation frequency in rad/s,
so ``|â|`` is the 0-peak amplitude (peak-to-peak is ``2|â|``) and
``angle(â)`` the phase lead over the reference ``cos(ωt)``.

For every frequency the dynamic stiffness

    Z(ω, Ω) = K + Ω·Krd − ω²·M + iω·(C + Ω·G)

is factorized sparse (``scipy.sparse.linalg.splu``) and solved for the one
load vector; only the requested output DOFs are kept, so memory is
O(nnz + n_freq·n_out), never ndof × ndof × n_freq. Ω is the running
(reference) speed and is independent of ω (0 for an impact-hammer test),
or one value per frequency point (synchronous unbalance response).
"""
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Optional, Sequence, TYPE_CHECKING, Union

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.errors import RotorModelError
from scipy.signal import find_peaks
import scipy.sparse as sp
import scipy.sparse.linalg as spla

if TYPE_CHECKING:
    from rotor_model import config
    from rotor_model.assembly import RotorModel

FRF_KINDS = ('receptance', 'mobility', 'accelerance')
FRF_UNITS = {'receptance': 'm/N', 'mobility': 'm/s/N', 'accelerance': 'm/s^2/N'}
METHODS = ('direct', 'modal')
# A DOF as the user names it: index, sensor name or 'STATION:DIR' (see resolve_dof).
DofSpec = Union[int, np.integer, str]
# Outputs: a sequence of DofSpec, or an output matrix (n_out, ndof) sparse.
Outputs = Union[Sequence[DofSpec], sp.spmatrix]


@dataclass(frozen=True)
class SpeedTerms:
    """
    Speed-proportional matrices of eq. 3 and the speed they are taken at.

    ``G`` (gyroscopic) and ``Krd`` (circulatory, rotating damping) are
    per rad/s of reference speed, shape (ndof, ndof); ``speed_rad_s`` is
    a scalar or an array (n_freq,) giving the speed at each frequency.
    """

    G: sp.spmatrix
    Krd: sp.spmatrix
    speed_rad_s: Union[float, np.ndarray] = 0.0


@dataclass(frozen=True)
class Unbalance:
    """
    One unbalance: shaft station, m·e in kg·m, angle in rad.

    The angle is measured at t = 0 from +y towards +z in the frame of the
    shaft's own rotation (see :func:`unbalance_force`).
    """

    station: str
    me_kg_m: float
    phase_rad: float = 0.0


def _aligned(matrices):
    """Return (indptr, indices, [data per matrix]) on the union CSC pattern."""
    pattern = sp.csc_matrix(abs(matrices[0]))
    for mat in matrices[1:]:
        pattern = pattern + abs(sp.csc_matrix(mat))
    pattern.sort_indices()
    coo = pattern.tocoo()
    datas = [np.asarray(sp.csr_matrix(mat)[coo.row, coo.col]).ravel() for mat in matrices]
    return pattern.indptr, pattern.indices, datas


def _check_inputs(M, force, freqs_rad_s, outputs):
    ndof = M.shape[0]
    force = np.asarray(force, dtype=complex)
    if force.shape != (ndof,):
        raise RotorModelError(
            f'force: shape {force.shape} does not match the model ({ndof} DOF); '
            'expected a vector (ndof,)')
    freqs = np.atleast_1d(np.asarray(freqs_rad_s, dtype=float))
    if freqs.ndim != 1 or not np.all(np.isfinite(freqs)) or np.any(freqs < 0):
        raise RotorModelError(
            'freqs_rad_s: frequencies must be a 1-D array of finite values >= 0 rad/s')
    if sp.issparse(outputs):
        if outputs.ndim != 2 or outputs.shape[1] != ndof or outputs.shape[0] == 0:
            raise RotorModelError(f'outputs: output matrix of shape {outputs.shape}; expected '
                                  f'(n_out >= 1, {ndof})')
        return force, freqs, sp.csr_matrix(outputs)
    outputs = np.atleast_1d(np.asarray(outputs, dtype=int))
    if outputs.size == 0 or outputs.min() < 0 or outputs.max() >= ndof:
        raise RotorModelError(
            f'outputs: DOF indices {outputs.tolist()} must lie in 0..{ndof - 1}')
    return force, freqs, selection_matrix(outputs, ndof)


def selection_matrix(dofs: ArrayLike, ndof: int) -> sp.csr_matrix:
    """Return the output matrix (n, ndof) CSR that picks DOF ``dofs`` (n,) int."""
    dofs = np.asarray(dofs, dtype=int)
    return sp.csr_matrix((np.ones(dofs.size), (np.arange(dofs.size), dofs)),
                         shape=(dofs.size, ndof))


def _speeds(speed_terms, n_freq):
    if speed_terms is None:
        return np.zeros(n_freq)
    try:
        return np.broadcast_to(np.asarray(speed_terms.speed_rad_s, dtype=float), (n_freq,))
    except ValueError:
        raise RotorModelError(
            f'speed_terms.speed_rad_s: give one speed or one per frequency ({n_freq}); got '
            f'shape {np.shape(speed_terms.speed_rad_s)}') from None


def harmonic_response(M: sp.spmatrix, C: sp.spmatrix, K: sp.spmatrix, force: ArrayLike,
                      freqs_rad_s: ArrayLike, outputs: Union[ArrayLike, sp.spmatrix],
                      speed_terms: Optional[SpeedTerms] = None, method: str = 'direct',
                      n_modes: Optional[int] = None) -> np.ndarray:
    """
    Steady-state response at ``outputs`` to one harmonic load vector.

    M, C, K: sparse (ndof, ndof) (any scipy format); force: complex
    (ndof,) phasor in N or N·m; freqs_rad_s: (n_freq,) excitation
    frequencies ω in rad/s; outputs: (n_out,) DOF indices or an output
    matrix (n_out, ndof) sparse (see :func:`output_matrix`); speed_terms:
    :class:`SpeedTerms` adding Ω·G to the damping and Ω·Krd to the
    stiffness (None: non-rotating). ``method='direct'`` factorizes the
    full sparse dynamic stiffness per frequency (exact); ``'modal'``
    superposes ``n_modes`` undamped modes of the symmetric stiffness
    enriched by the quasi-static load shape (Ritz vectors, so the static
    response is kept) and accurate below the highest kept mode, with the full
    non-proportional damping, gyroscopic and circulatory terms projected.

    Returns the complex receptance-type response (n_freq, n_out) in m
    (or rad) per the load's unit, convention of the module docstring.
    """
    force, freqs, outputs = _check_inputs(M, force, freqs_rad_s, outputs)
    if method not in METHODS:
        raise RotorModelError(f'method: {method!r} is not one of {", ".join(METHODS)}')
    ndof = M.shape[0]
    zero = sp.csr_matrix((ndof, ndof))
    G = zero if speed_terms is None else speed_terms.G
    Krd = zero if speed_terms is None else speed_terms.Krd
    speeds = _speeds(speed_terms, freqs.size)
    if method == 'modal':
        return _modal_response(M, C, K, G, Krd, force, freqs, speeds, outputs, n_modes)
    indptr, indices, (m, c, k, g, krd) = _aligned([M, C, K, G, Krd])
    response = np.empty((freqs.size, outputs.shape[0]), dtype=complex)
    for i, (omega, speed) in enumerate(zip(freqs, speeds)):
        data = k + speed * krd - omega ** 2 * m + 1j * omega * (c + speed * g)
        Z = sp.csc_matrix((data, indices, indptr), shape=(ndof, ndof))
        try:
            x = spla.splu(Z).solve(force)
        except RuntimeError as err:
            raise RotorModelError(
                f'dynamic stiffness is singular at {omega / (2 * np.pi):.6g} Hz and speed '
                f'{speed * 30 / np.pi:.6g} rpm (undamped resonance or unrestrained rigid-body '
                'motion at 0 Hz); shift the frequency grid or add damping') from err
        response[i] = outputs @ x
    return response


def _ritz_basis(M, K, force, n_modes):
    """Undamped modes of the symmetric part of K plus the quasi-static load shape."""
    ndof = M.shape[0]
    n_modes = min(int(n_modes), ndof - 2)
    Ks = sp.csc_matrix((K + K.T) * 0.5)
    Ms = sp.csc_matrix((M + M.T) * 0.5)
    # A negative shift keeps K - σM regular for free-free rotors (rigid modes at 0 Hz).
    sigma = -1e-3 * abs(Ks.diagonal()).max() / max(abs(Ms.diagonal()).max(), 1e-300)
    _, phi = spla.eigsh(Ks, k=n_modes, M=Ms, sigma=sigma, which='LM')
    static = spla.splu(sp.csc_matrix(Ks - sigma * Ms, dtype=complex)).solve(force)
    basis = np.column_stack([phi, static.real, static.imag])
    q, r = np.linalg.qr(basis)
    keep = np.abs(np.diag(r)) > 1e-10 * np.abs(np.diag(r)).max()
    return q[:, keep]


def _modal_response(M, C, K, G, Krd, force, freqs, speeds, outputs, n_modes):
    if n_modes is None or int(n_modes) < 1:
        raise RotorModelError('n_modes: modal superposition needs n_modes >= 1')
    basis = _ritz_basis(M, K, force, n_modes)
    reduced = [basis.T @ (mat @ basis) for mat in (M, C, K, G, Krd)]
    m, c, k, g, krd = reduced
    f = basis.T @ force
    out_rows = outputs @ basis
    response = np.empty((freqs.size, outputs.shape[0]), dtype=complex)
    for i, (omega, speed) in enumerate(zip(freqs, speeds)):
        Z = k + speed * krd - omega ** 2 * m + 1j * omega * (c + speed * g)
        response[i] = out_rows @ np.linalg.solve(Z, f)
    return response


def convert_kind(receptance: np.ndarray, freqs_rad_s: ArrayLike, kind: str) -> np.ndarray:
    """
    Convert a receptance (n_freq, ...) to ``kind`` at ω (n_freq,) in rad/s.

    mobility = iω·H (m/s/N), accelerance = −ω²·H (m/s²/N).
    """
    if kind not in FRF_KINDS:
        raise RotorModelError(f'kind: {kind!r} is not one of {", ".join(FRF_KINDS)}')
    omega = np.asarray(freqs_rad_s, dtype=float).reshape((-1,) + (1,) * (receptance.ndim - 1))
    if kind == 'mobility':
        return 1j * omega * receptance
    if kind == 'accelerance':
        return -omega ** 2 * receptance
    return receptance


def resolve_dof(model: 'RotorModel', spec: DofSpec) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (dofs (k,), weights (k,)) that ``spec`` reads: sum(weights * q[dofs]).

    ``spec``: a DOF index, a sensor name (a sensor at a point of a rigid
    body reads several DOF, see ``RotorModel.sensor_probe``) or
    ``'STATION:DIR'`` with DIR one of y, rz, z, ry, x, rx (the core DOF names).
    """
    if isinstance(spec, (int, np.integer)):
        if not 0 <= int(spec) < model.ndof:
            raise RotorModelError(f'DOF index {spec} outside 0..{model.ndof - 1}')
        return np.array([int(spec)]), np.ones(1)
    spec = str(spec).strip()
    if spec in model.sensor_names:
        return model.sensor_probe(spec)
    if ':' not in spec:
        raise RotorModelError(
            f'{spec!r} is neither a sensor of the config ({", ".join(model.sensor_names)}) '
            'nor STATION:DIR (for example "shaft@120 mm:y")')
    station, direction = spec.rsplit(':', 1)
    return np.array([model.dof(station.strip(), direction.strip())]), np.ones(1)


def output_matrix(model: 'RotorModel', specs: Outputs) -> sp.csr_matrix:
    """
    Return the output matrix (n_out, ndof) CSR of ``specs`` (see :func:`resolve_dof`).

    Row i maps the DOF vector to output i; by reciprocity its transpose is
    the load vector of a unit force along that output. An output matrix
    given as ``specs`` is returned as it is.
    """
    if sp.issparse(specs):
        return sp.csr_matrix(specs)
    rows = [resolve_dof(model, spec) for spec in specs]
    if not rows:
        raise RotorModelError('outputs: give at least one DOF, sensor or STATION:DIR')
    row_index = np.concatenate([np.full(d.size, i) for i, (d, _) in enumerate(rows)])
    return sp.csr_matrix((np.concatenate([w for _, w in rows]),
                          (row_index, np.concatenate([d for d, _ in rows]))),
                         shape=(len(rows), model.ndof))


def stations_of(config: 'config.RigConfig', specs: Iterable[DofSpec]) -> list[str]:
    """
    Shaft stations named by 'STATION:DIR' specs (not sensor names).

    Pass them as extra stations to ``build_model`` so that a position
    between mesh nodes becomes a node.
    """
    sensors = {s.name for s in config.sensors}
    found = []
    for spec in specs:
        spec = str(spec).strip()
        if spec in sensors or ':' not in spec:
            continue
        station = spec.rsplit(':', 1)[0].strip()
        if '@' in station:
            found.append(station)
    return found


def frf(model: 'RotorModel', input_dof: DofSpec, output_dofs: Outputs, freqs_hz: ArrayLike,
        speed_rad_s: float = 0.0, kind: str = 'receptance', method: str = 'direct',
        n_modes: Optional[int] = None) -> np.ndarray:
    """
    Frequency response functions of a built model at a fixed running speed.

    input_dof: DOF index, sensor name or 'STATION:DIR' where a unit
    force (N) or moment (N·m) acts (at a body point: its force and
    moment about the CG); output_dofs: sequence of the same or an output
    matrix;
    freqs_hz: (n_freq,) excitation frequencies in Hz; speed_rad_s: the
    reference running speed (independent of the excitation frequency).
    kind: receptance (m/N), mobility (m/s/N) or accelerance (m/s²/N).
    Returns complex (n_freq, n_out).
    """
    outs = output_matrix(model, output_dofs)
    omega = 2 * np.pi * np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    force = np.zeros(model.ndof, dtype=complex)
    dofs, weights = resolve_dof(model, input_dof)
    force[dofs] = weights
    terms = SpeedTerms(model.G, model.Krd, float(speed_rad_s))
    H = harmonic_response(model.M, model.C, model.K, force, omega, outs, terms,
                          method=method, n_modes=n_modes)
    return convert_kind(H, omega, kind)


def shaft_speed_ratio(model: 'RotorModel', station: str) -> float:
    """Speed ratio (shaft speed / reference speed) of the shaft a station lies on."""
    shaft = str(station).split('@', 1)[0].strip()
    for s in model.config.shafts:
        if s.name == shaft:
            return float(s.speed_ratio)
    names = ', '.join(s.name for s in model.config.shafts)
    raise RotorModelError(
        f'unbalance station {station!r}: {shaft!r} is not a shaft of the config '
        f'(shafts: {names}); an unbalance sits on a rotating shaft station "shaft@position"')


def unbalance_force(model: 'RotorModel', station: str, me_kg_m: float, phase_rad: float,
                    speed_rad_s: float = 1.0) -> np.ndarray:
    """
    Return the synchronous unbalance load phasor (ndof,) complex in N at one speed.

    The shaft of ``station`` turns at Ω_s = r·Ω (r its speed_ratio, Ω =
    ``speed_rad_s`` the reference speed, positive about +x) so the mass
    angle is θ(t) = Ω_s·t + φ from +y towards +z and the force is
    F_y = m·e·Ω_s²·cos θ, F_z = m·e·Ω_s²·sin θ. At the excitation
    frequency ω = |Ω_s| with s = sign(Ω_s) the phasors are
    F̂_y = m·e·ω²·exp(i·s·φ) and F̂_z = −i·s·F̂_y (z lags y by 90° for
    forward rotation). The default speed 1 rad/s gives the load per
    (rad/s)² of reference speed, m·e·r².
    """
    if not np.isfinite(me_kg_m) or me_kg_m < 0:
        raise RotorModelError(f'unbalance at {station}: m*e = {me_kg_m} kg*m must be >= 0')
    shaft_speed = shaft_speed_ratio(model, station) * float(speed_rad_s)
    sign = 1.0 if shaft_speed >= 0 else -1.0
    fy = me_kg_m * shaft_speed ** 2 * np.exp(1j * sign * phase_rad)
    force = np.zeros(model.ndof, dtype=complex)
    force[model.dof(station, 'y')] += fy
    force[model.dof(station, 'z')] += -1j * sign * fy
    return force


def _as_unbalance(item):
    if isinstance(item, Unbalance):
        return item
    if hasattr(item, 'at') and hasattr(item, 'me'):   # config.Unbalance of a sensor
        return Unbalance(item.at, float(item.me), float(item.phase))
    if isinstance(item, dict):
        return Unbalance(item['station'], float(item['me_kg_m']), float(item.get('phase_rad', 0)))
    station, me, *phase = item
    return Unbalance(str(station), float(me), float(phase[0]) if phase else 0.0)


def unbalance_response(model: 'RotorModel',
                       unbalances: Iterable[Union[Unbalance, 'config.Unbalance',
                                                  Mapping[str, Any], Sequence[Any]]],
                       speeds_rad_s: ArrayLike, output_dofs: Outputs, method: str = 'direct',
                       n_modes: Optional[int] = None) -> np.ndarray:
    """
    Return the synchronous response (n_speed, n_out) complex in m to unbalances.

    unbalances: sequence of :class:`Unbalance`, config sensor unbalances
    or (station, me_kg_m, phase_rad) tuples, all on shafts of the same |speed_ratio| r (their
    responses are then at the one frequency ω = |r|·Ω and add as
    phasors); speeds_rad_s: (n_speed,) reference speeds Ω; output_dofs:
    DOF indices, sensor names or 'STATION:DIR', or an output matrix. The gyroscopic and
    rotating-damping terms are taken at the same Ω (model.system(Ω)).
    Phase convention: see :func:`unbalance_force`.
    """
    items = [_as_unbalance(u) for u in unbalances]
    if not items:
        raise RotorModelError('unbalances: give at least one (station, m*e, phase)')
    ratios = {abs(shaft_speed_ratio(model, u.station)) for u in items}
    if len(ratios) > 1:
        raise RotorModelError(
            f'unbalances on shafts with different |speed_ratio| {sorted(ratios)} excite '
            'different frequencies and do not add as phasors; compute each group separately')
    ratio = ratios.pop()
    if ratio == 0:
        raise RotorModelError('unbalances: the shaft does not turn (speed_ratio 0)')
    speeds = np.atleast_1d(np.asarray(speeds_rad_s, dtype=float))
    if np.any(speeds <= 0) or not np.all(np.isfinite(speeds)):
        raise RotorModelError('speeds: unbalance response needs finite speeds > 0 rad/s')
    outs = output_matrix(model, output_dofs)
    # Load per unit ω²: the Ω² growth is applied after the solve.
    per_omega2 = sum(unbalance_force(model, u.station, u.me_kg_m, u.phase_rad, 1.0 / ratio)
                     for u in items)
    omega = ratio * speeds
    terms = SpeedTerms(model.G, model.Krd, speeds)
    x = harmonic_response(model.M, model.C, model.K, per_omega2, omega, outs, terms,
                          method=method, n_modes=n_modes)
    return x * (omega ** 2)[:, None]


def pick_peaks(x: ArrayLike, magnitude: ArrayLike, prominence_db: float = 6.0,
               floor_db: Optional[float] = None,
               refine: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """
    Resonance peaks of a magnitude curve by prominence (scipy.signal.find_peaks).

    x: (n,) increasing abscissa (Hz or rpm); magnitude: (n,) > 0;
    prominence_db: how far (dB, 20·log10) a peak must stand above the
    higher of its two neighbouring valleys; floor_db: peaks more than
    this far below the curve's maximum are ignored (noise at the ends of a
    hammer-test band, where the coherence is poor). With ``refine`` a parabola
    through the three points around each maximum (in dB) gives the peak
    abscissa between grid points. Returns (x_peak, index) arrays.
    """
    x = np.asarray(x, dtype=float)
    level = 20 * np.log10(np.maximum(np.abs(magnitude), 1e-300))
    height = None if floor_db is None else level.max() - floor_db
    idx, _ = find_peaks(level, prominence=prominence_db, height=height)
    xp = x[idx].copy()
    if refine:
        for j, i in enumerate(idx):
            if 0 < i < x.size - 1:
                coef = np.polyfit(x[i - 1:i + 2] - x[i], level[i - 1:i + 2], 2)
                if coef[0] < 0:
                    xp[j] = x[i] + np.clip(-coef[1] / (2 * coef[0]), x[i - 1] - x[i],
                                           x[i + 1] - x[i])
    return xp, idx


def half_power_points(x: ArrayLike, amplitude: ArrayLike, index: int) -> tuple[float, float]:
    """
    Half-power abscissae (x1, x2) around the peak ``amplitude[index]``.

    The amplitude falls to peak/√2 at x1 < x_peak < x2 (linear
    interpolation); a side that does not fall that far inside the data
    gives NaN.
    """
    x = np.asarray(x, dtype=float)
    amp = np.abs(np.asarray(amplitude))
    level = amp[index] / np.sqrt(2.0)
    x1 = x2 = np.nan
    for i in range(index, 0, -1):
        if amp[i - 1] <= level:
            x1 = np.interp(level, [amp[i - 1], amp[i]], [x[i - 1], x[i]])
            break
    for i in range(index, x.size - 1):
        if amp[i + 1] <= level:
            x2 = np.interp(level, [amp[i + 1], amp[i]], [x[i + 1], x[i]])
            break
    return x1, x2


def amplification_factor_half_power(x: ArrayLike, amplitude: ArrayLike, index: int) -> float:
    """
    Return the API 684 amplification factor N_c / (N2 − N1) of the peak at ``index``.

    x: (n,) speeds (rpm) or frequencies; amplitude: (n,). NaN when a
    half-power point lies outside the data.
    """
    x1, x2 = half_power_points(x, amplitude, index)
    return float(np.asarray(x, dtype=float)[index] / (x2 - x1))


@dataclass
class ResponsePeak:
    """
    A resonance peak of a run-up (unbalance) response, API 684 style.

    ``rpm`` reference speed of the peak (refined between grid points);
    ``amplitude_0pk_m`` |x̂| there (m, or rad for a rotational DOF);
    ``amplification_factor`` N_c/(N2 − N1) by the half-power method (NaN
    when a half-power point is outside the speed range); margins in % as
    :mod:`rotor_model.api684` defines them (NaN without operating range).
    """

    rpm: float
    amplitude_0pk_m: float
    amplification_factor: float
    required_margin_pct: float
    actual_margin_pct: float


def response_peaks(speeds_rpm: ArrayLike, response: ArrayLike,
                   operating_range_rpm: Optional[tuple[float, float]] = None,
                   prominence_db: float = 3.0) -> list[ResponsePeak]:
    """
    Peaks of |response| (n_speed,) against speed (rpm) with AF and separation margins.

    operating_range_rpm: (min, max) of the continuous operating range, or
    None. Returns a list of :class:`ResponsePeak` sorted by speed.
    """
    from rotor_model import api684
    rpm = np.asarray(speeds_rpm, dtype=float)
    amp = np.abs(np.asarray(response))
    peaks = []
    for n_c, i in zip(*pick_peaks(rpm, amp, prominence_db)):
        af = amplification_factor_half_power(rpm, amp, i)
        if operating_range_rpm is None:
            required = actual = np.nan
        else:
            low, high = operating_range_rpm
            required = api684.required_margin_pct(af, n_c, low, high) if np.isfinite(af) \
                else np.nan
            actual = api684.actual_margin_pct(n_c, low, high)
        peaks.append(ResponsePeak(float(n_c), float(amp[i]), af, float(required),
                                  float(actual)))
    return peaks
