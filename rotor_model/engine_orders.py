"""
Engine-order forced response: vibratory torque per shaft segment and coupling.

A z-cylinder engine of s strokes has a crank torque that repeats every s/2
crank revolutions, so its harmonics sit at the engine orders
n = k·2/s (k = 1, 2, ...) of the crank speed: 0.5, 1, 1.5 ... for a
four-stroke, 1, 2, 3 ... for a two-stroke. The harmonic amplitudes come as
a table per order (0-peak N·m, full load), optionally with a no-load
(motoring, inertia-only) amplitude so the table scales with load:
T_n(load) = T_n,0 + load·(T_n,full − T_n,0); or from first principles
(gas pressure and reciprocating inertia on the slider crank, the config's
``engine.excitation``, :mod:`rotor_model.engine_excitation`).

Each harmonic drives the crank station's torsion DOF (and, with a
``reaction`` body, the opposite torque on the engine block's roll DOF, which
couples into lateral block and shaft motion through the mounts) at
ω = n·|r|·Ω, with r the crank shaft's speed ratio and Ω the reference
speed; the gyroscopic and rotating-damping terms use Ω. The steady-state
torque in every torsional link (shaft element or coupling) is
T = −(K_ab + iω·C_ab)·(φ_a − φ_b), positive when a leads b. Complex
convention of :mod:`rotor_model.forced`.
"""
from dataclasses import dataclass
from typing import Any, cast, Iterable, Mapping, Optional, Sequence, TYPE_CHECKING, Union

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.engine_excitation import torque_harmonics
from rotor_model.errors import RotorModelError
from rotor_model.forced import (
    DofSpec,
    harmonic_response,
    output_matrix,
    selection_matrix,
    shaft_speed_ratio,
    SpeedTerms,
)
from rotor_model.units import parse_quantity
import scipy.sparse as sp

if TYPE_CHECKING:
    from rotor_model.assembly import RotorModel


@dataclass(frozen=True)
class EngineHarmonic:
    """
    One engine torque harmonic: order, 0-peak amplitudes (N·m), phase (rad).

    ``amplitude_nm`` at full load; ``amplitude_no_load_nm`` the motoring
    (inertia) amplitude at zero load (0: the harmonic scales with load).
    """

    order: float
    amplitude_nm: float
    amplitude_no_load_nm: float = 0.0
    phase_rad: float = 0.0

    def amplitude_at(self, load: float) -> float:
        """0-peak amplitude (N·m) at ``load`` (0 = motoring, 1 = full load)."""
        return self.amplitude_no_load_nm + load * (self.amplitude_nm - self.amplitude_no_load_nm)


def engine_orders(cylinders: int, strokes: int, max_order: float) -> np.ndarray:
    """Orders of the engine torque harmonics up to ``max_order``: k·2/strokes."""
    if strokes not in (2, 4) or cylinders < 1:
        raise RotorModelError(f'engine: {cylinders} cylinders, {strokes} strokes; '
                              'cylinders >= 1 and strokes 2 or 4')
    step = 2.0 / strokes
    return step * np.arange(1, int(np.floor(max_order / step + 1e-9)) + 1)


def major_orders(cylinders: int, strokes: int, max_order: float) -> np.ndarray:
    """Return the firing orders k·cylinders·2/strokes (even firing: cylinders in phase)."""
    step = 2.0 * cylinders / strokes
    return step * np.arange(1, int(np.floor(max_order / step + 1e-9)) + 1)


def read_harmonics(rows: Iterable[Any], path: str = 'engine.harmonics') -> list[EngineHarmonic]:
    """
    Harmonic table rows -> EngineHarmonic list.

    rows: dicts ``{order, amplitude, amplitude_no_load?, phase?}``;
    amplitudes N·m (numbers or unit strings), phase rad (or '30 deg').
    """
    table = []
    for i, row in enumerate(rows):
        where = f'{path}[{i}]'
        if not isinstance(row, dict) or 'order' not in row or 'amplitude' not in row:
            raise RotorModelError(f'{where}: give {{order, amplitude[, amplitude_no_load, '
                                  f'phase]}}; got {row!r}')
        order = float(row['order'])
        if not order > 0:
            raise RotorModelError(f'{where}.order: {order} must be > 0')
        table.append(EngineHarmonic(
            order, parse_quantity(row['amplitude'], 'N*m', f'{where}.amplitude'),
            parse_quantity(row.get('amplitude_no_load', 0.0), 'N*m',
                           f'{where}.amplitude_no_load'),
            parse_quantity(row.get('phase', 0.0), 'rad', f'{where}.phase')))
    return table


def engine_torques(harmonics: Iterable[EngineHarmonic], cylinders: int, strokes: int,
                   load: float = 1.0, per_cylinder: bool = False) -> dict[float, complex]:
    """
    Complex engine torque per order: dict order -> N·m phasor at ``load``.

    Orders must be multiples of 2/strokes. With ``per_cylinder`` the table
    holds one cylinder's harmonics and even firing (interval 720°/z or
    360°/z) sums the cylinders: z× at the major orders, 0 elsewhere.
    """
    if load < 0:
        raise RotorModelError(f'load: {load} must be >= 0 (0 motoring, 1 full load)')
    step = 2.0 / strokes
    torques = {}
    for h in harmonics:
        if abs(h.order / step - round(h.order / step)) > 1e-9:
            raise RotorModelError(
                f'engine harmonic order {h.order:g} is not a multiple of {step:g}, the '
                f'lowest order of a {strokes}-stroke engine')
        value = h.amplitude_at(load) * np.exp(1j * h.phase_rad)
        if per_cylinder:
            firing = 2 * np.pi * (strokes / 2) * np.arange(cylinders) / cylinders
            value *= np.sum(np.exp(1j * h.order * firing))
        torques[h.order] = torques.get(h.order, 0.0) + value
    return torques


@dataclass(frozen=True)
class TorsionalLink:
    """
    A torsional spring between two torsion DOFs: a shaft element or a coupling.

    ``segment`` groups links for the summary (shaft or coupling name).
    """

    name: str
    segment: str
    dof_a: int
    dof_b: int


def _label(name):
    """('xhd', '0.05') from 'xhd@0.05:rx'; (body, '') from 'engine_block:rx'."""
    station = name.rsplit(':', 1)[0]
    shaft, _, x = station.partition('@')
    return shaft, x


def torsional_links(model: 'RotorModel') -> list[TorsionalLink]:
    """Every torsional link of a model (off-diagonal K or C between two 'rx' DOFs)."""
    cfg = model.config
    rx = np.array([i for i, n in enumerate(model.dofs.names) if n.endswith(':rx')])
    named = {}
    for c in cfg.couplings:
        pair = sorted((model.dof(c.between[0], 'rx'), model.dof(c.between[1], 'rx')))
        named[tuple(pair)] = ('coupling ' + c.name, c.name)
    for b in cfg.bearings:
        if b.to != 'ground':
            pair = sorted((model.dof(b.at, 'rx'), model.dof(b.to, 'rx')))
            named[tuple(pair)] = ('bearing ' + b.name, b.name)
    block = abs(sp.csr_matrix(model.K)[rx][:, rx]) + abs(sp.csr_matrix(model.C)[rx][:, rx])
    coo = sp.triu(block, k=1).tocoo()
    links = []
    for i, j in sorted(zip(rx[coo.row], rx[coo.col])):
        a, b = model.dofs.names[i], model.dofs.names[j]
        if (i, j) in named:
            name, segment = named[(i, j)]
        else:
            (sa, xa), (sb, xb) = _label(a), _label(b)
            if sa == sb and xa and xb:
                name, segment = f'shaft {sa} {xa}-{xb} m', sa
            else:
                name, segment = f'{a} - {b}', f'{sa}-{sb}'
        links.append(TorsionalLink(name, segment, int(i), int(j)))
    return links


@dataclass
class EngineOrderResult:
    """
    Engine-order response over a speed range.

    ``speeds_rpm`` (n_speed,) reference speeds; ``orders`` (n_order,) engine
    orders of the crank; ``links`` the torsional links; ``torque_nm``
    complex (n_order, n_speed, n_link) vibratory torque, 0-peak;
    ``outputs`` / ``response`` (n_order, n_speed, n_out) the requested DOF
    responses (m or rad).
    """

    speeds_rpm: np.ndarray
    orders: np.ndarray
    links: list
    torque_nm: np.ndarray
    outputs: list
    response: np.ndarray

    def segment_torque_nm(self) -> dict[str, np.ndarray]:
        """Per shaft/coupling: max |torque| over its links, (n_order, n_speed) N·m."""
        segments = {}
        for k, link in enumerate(self.links):
            segments.setdefault(link.segment, []).append(k)
        return {s: np.abs(self.torque_nm[:, :, ks]).max(axis=2) for s, ks in segments.items()}

    def total_torque_nm(self) -> np.ndarray:
        """Sum over orders of |torque| (n_speed, n_link): the in-phase upper bound, N·m."""
        return np.abs(self.torque_nm).sum(axis=0)


def engine_order_response(model: 'RotorModel', at: str,
                          harmonics: Optional[Sequence[Union[EngineHarmonic,
                                                             Mapping[str, Any]]]],
                          speeds_rad_s: ArrayLike, cylinders: Optional[int] = None,
                          strokes: Optional[int] = None, load: float = 1.0,
                          per_cylinder: bool = False, reaction: Optional[str] = None,
                          outputs: Sequence[DofSpec] = ()) -> EngineOrderResult:
    """
    Steady-state response to engine torque harmonics across a speed range.

    at: crank station the gas torque acts on ('crank@start'); harmonics:
    :class:`EngineHarmonic` list (or table rows for :func:`read_harmonics`),
    or None for the config's ``engine.excitation`` (gas and inertia torque
    from first principles, :mod:`rotor_model.engine_excitation`; per-speed
    phasors at the crank speed |r|·Ω);
    speeds_rad_s: (n_speed,) reference speeds > 0; cylinders/strokes
    default to the config's engine; load in [0, 1+]; reaction: body name
    taking the opposite torque (engine block) or None; outputs: extra
    DOFs (sensor names, 'STATION:DIR', indices). Returns
    :class:`EngineOrderResult`.
    """
    engine = model.config.engine
    cylinders = cylinders if cylinders is not None else getattr(engine, 'cylinders', None)
    strokes = strokes if strokes is not None else getattr(engine, 'strokes', None)
    if cylinders is None or strokes is None:
        raise RotorModelError('engine: the config has no engine {cylinders, strokes}; '
                              'give cylinders and strokes')
    speeds = np.atleast_1d(np.asarray(speeds_rad_s, dtype=float))
    if speeds.size == 0 or np.any(speeds <= 0):
        raise RotorModelError('speeds: engine-order response needs speeds > 0 rad/s')
    ratio = abs(shaft_speed_ratio(model, at))
    # order -> torque phasor (N·m): one per speed (n_speed,), or one for all speeds
    torques: Mapping[float, Union[complex, np.ndarray]]
    if harmonics is None:
        excitation = getattr(engine, 'excitation', None)
        if excitation is None:
            raise RotorModelError('engine: no harmonic table given and the config has no '
                                  'engine.excitation (slider crank and cylinder pressure)')
        torques = torque_harmonics(excitation, cylinders, strokes, ratio * speeds, load)
    else:
        if harmonics and isinstance(harmonics[0], dict):
            table = read_harmonics(harmonics)
        else:   # a table of EngineHarmonic records already
            table = cast(list[EngineHarmonic], harmonics)
        torques = engine_torques(table, cylinders, strokes, load, per_cylinder)
    crank = model.dof(at, 'rx')
    links = torsional_links(model)
    out_rows = output_matrix(model, outputs) if len(outputs) else \
        sp.csr_matrix((0, model.ndof))
    link_dofs = sorted({d for link in links for d in (link.dof_a, link.dof_b)})
    # The link DOF (for the torques) then the outputs, one solve.
    solve_rows = sp.vstack([selection_matrix(link_dofs, model.ndof), out_rows], format='csr')
    position = {d: k for k, d in enumerate(link_dofs)}
    K, C = sp.csr_matrix(model.K), sp.csr_matrix(model.C)
    orders = np.array(sorted(torques))
    torque = np.zeros((orders.size, speeds.size, len(links)), dtype=complex)
    response = np.zeros((orders.size, speeds.size, out_rows.shape[0]), dtype=complex)
    terms = SpeedTerms(model.G, model.Krd, speeds)
    # Unit torque per order, scaled per speed: the response is linear in the torque.
    unit = np.zeros(model.ndof, dtype=complex)
    unit[crank] = 1.0
    if reaction is not None:
        unit[model.dof(reaction, 'rx')] -= 1.0
    for o, order in enumerate(orders):
        amplitude = np.broadcast_to(np.asarray(torques[order], dtype=complex), speeds.shape)
        omega = order * ratio * speeds
        if not np.any(amplitude):
            continue
        x = harmonic_response(model.M, model.C, model.K, unit, omega, solve_rows, terms) \
            * amplitude[:, None]
        for k, link in enumerate(links):
            a, b = link.dof_a, link.dof_b
            dyn = K[a, b] + 1j * omega * C[a, b]
            torque[o, :, k] = -dyn * (x[:, position[a]] - x[:, position[b]])
        response[o] = x[:, len(link_dofs):]
    return EngineOrderResult(speeds * 30 / np.pi, orders, links, torque,
                             [str(o) for o in outputs], response)
