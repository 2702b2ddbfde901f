"""
Engine torque from first principles: gas pressure and reciprocating inertia on a slider crank.

One cylinder (bore B, crank radius r = stroke/2, con-rod length l,
λ = r/l) at crank angle θ from its firing top dead centre has the piston
travel from TDC

    s(θ) = r (1 − cos θ) + l (1 − sqrt(1 − λ² sin² θ)),

and puts on the crank the torque

    T(θ) = [(p(θ) − p_cc) A − m_rec Ω² s''(θ)] s'(θ)       (N·m)

with A = πB²/4, p the cylinder pressure, p_cc the crankcase pressure,
m_rec the reciprocating mass (piston, pin, rings, the small-end share of
the con-rod) and s' = ds/dθ, s'' = d²s/dθ² at constant crank speed Ω.
The inertia part has the classical series (Den Hartog; Heywood, Internal
Combustion Engine Fundamentals, sec. 2.2 / Taylor vol. 2, ch. 8)

    T_inertia = m_rec r² Ω² [λ/4 sin θ − 1/2 sin 2θ − 3λ/4 sin 3θ − λ²/4 sin 4θ + O(λ³)].

The pressure comes from a CSV (crank angle in deg from firing TDC, pressure
with the unit in the config) or from a single-zone Wiebe heat-release
model: dp/dθ = (γ − 1)/V dQ/dθ − γ p/V dV/dθ over compression and
expansion, x_b = 1 − exp(−a ((θ − θ_0)/Δθ)^(m+1)), and the intake
pressure over the gas-exchange strokes (pumping loop neglected).

Cylinder i fires at crank angle ψ_i (``firing_angles``, or ``firing_order``
with even intervals 720°/z, 360°/z for a two-stroke), so the engine torque
is Σ_i T(θ − ψ_i). Its Fourier series over one cycle (720° or 360°) gives
the engine-order phasors T_n with T(t) = Re Σ T_n e^{i n Ω t} (the complex
convention of :mod:`rotor_model.forced`): gas phasors do not depend on
speed; inertia phasors scale with Ω².
"""
import csv
import math
import pathlib
from typing import Any, Optional

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field, model_validator, ValidationError
from rotor_model.config import _Strict, Angle, Length, Mass, Pressure
from rotor_model.errors import RotorModelError
from rotor_model.units import parse_quantity

SAMPLES_PER_DEG = 4          # crank-angle resolution of the cycle (Fourier and Wiebe)
ATMOSPHERE_PA = 101325.0


class Wiebe(_Strict):
    """
    Single-zone Wiebe heat release of one cylinder (full load).

    ``start`` combustion start, crank angle from firing TDC (negative =
    before TDC); ``duration`` Δθ; ``heat_per_cycle`` Q released per cycle
    (J, e.g. fuel mass × lower heating value × combustion efficiency); ``a``,
    ``m`` the Wiebe efficiency and form factors; ``gamma`` ratio of specific heats.
    """

    compression_ratio: float = Field(gt=1, le=30)
    heat_per_cycle: float = Field(gt=0)
    start: Angle = math.radians(-10.0)
    duration: Angle = Field(default=math.radians(50.0), gt=0)
    a: float = Field(default=5.0, gt=0)
    m: float = Field(default=2.0, ge=0)
    gamma: float = Field(default=1.35, gt=1, le=1.67)
    intake_pressure: Pressure = Field(default=ATMOSPHERE_PA, gt=0)


class PressureCurve(_Strict):
    """A measured cylinder-pressure cycle: CSV of crank angle (deg from firing TDC), pressure."""

    csv: str
    unit: str = 'Pa'


class EngineExcitation(_Strict):
    """
    Slider-crank geometry, firing and cylinder pressure of an engine (``engine.excitation``).

    Give ``pressure`` (a CSV) or ``wiebe`` (or neither: inertia torque only).
    ``firing_angles`` crank angle of each cylinder's firing TDC (cylinder
    order), or ``firing_order`` (cylinder numbers from 1) with even
    intervals; default even firing in cylinder order. ``max_order`` the
    highest engine order kept.
    """

    bore: Length = Field(gt=0)
    stroke: Length = Field(gt=0)
    con_rod: Length = Field(gt=0)
    reciprocating_mass: Mass = Field(ge=0)
    crankcase_pressure: Pressure = Field(default=ATMOSPHERE_PA, ge=0)
    firing_angles: Optional[list[Angle]] = None
    firing_order: Optional[list[int]] = None
    pressure: Optional[PressureCurve] = None
    wiebe: Optional[Wiebe] = None
    max_order: float = Field(default=12.0, gt=0, le=100)

    @model_validator(mode='after')
    def _consistent(self) -> 'EngineExcitation':
        if self.con_rod <= self.stroke / 2:
            raise ValueError(f'con_rod {self.con_rod:.6g} m must be longer than the crank radius '
                             f'stroke/2 = {self.stroke / 2:.6g} m')
        if self.pressure is not None and self.wiebe is not None:
            raise ValueError('give pressure (a CSV) or wiebe, not both')
        if self.firing_angles is not None and self.firing_order is not None:
            raise ValueError('give firing_angles or firing_order, not both')
        return self


def parse_excitation(value: Any) -> EngineExcitation:
    """
    Validate a config ``engine.excitation`` mapping; ValueError with the field path on error.

    Used by :class:`rotor_model.config.Engine` so errors read like every other config error.
    """
    if isinstance(value, EngineExcitation):
        return value
    try:
        return EngineExcitation.model_validate(value)
    except ValidationError as err:
        first = err.errors()[0]
        where = '.'.join(str(p) for p in first['loc'])
        raise ValueError(f'{where}: {first["msg"]} (got {first.get("input")!r})'
                         if where else first['msg']) from None


def piston_kinematics(theta: np.ndarray, stroke: float,
                      con_rod: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Piston travel from TDC s (m), ds/dθ (m/rad) and d²s/dθ² (m/rad²) at crank angles θ (rad).

    Exact slider crank, crank radius stroke/2, con-rod length ``con_rod``; arrays like θ.
    """
    r, lam = stroke / 2.0, stroke / 2.0 / con_rod
    sin, cos = np.sin(theta), np.cos(theta)
    root = np.sqrt(1.0 - (lam * sin) ** 2)
    s = r * (1.0 - cos) + con_rod * (1.0 - root)
    ds = r * sin * (1.0 + lam * cos / root)
    d2s = r * (cos + lam * (cos * cos - sin * sin) / root + lam ** 3 * sin ** 2 * cos ** 2
               / root ** 3)
    return s, ds, d2s


def inertia_series(order: int, lam: float) -> float:
    """
    Closed-form sin coefficient of crank order ``order`` (1..4) of T_inertia / (m r² Ω²).

    The λ-series of the module docstring, to O(λ³) (orders 1, 3) and O(λ⁴) (2, 4).
    """
    table = {1: lam / 4.0, 2: -0.5, 3: -0.75 * lam, 4: -lam * lam / 4.0}
    if order not in table:
        raise RotorModelError(f'inertia_series: order {order} (the series has 1..4)')
    return table[order]


def cycle_angles(strokes: int) -> np.ndarray:
    """Crank angles (rad) over one working cycle, 0 at firing TDC: (n,) over 720° or 360°."""
    span = 180.0 * strokes
    return np.radians(np.arange(int(span * SAMPLES_PER_DEG)) / SAMPLES_PER_DEG)


def read_pressure_csv(curve: PressureCurve, strokes: int) -> np.ndarray:
    """
    Cylinder pressure (Pa) of ``curve`` on :func:`cycle_angles` (periodic interpolation).

    The CSV has a header line then rows ``crank angle deg, pressure`` (unit
    ``curve.unit``); angles from firing TDC, any range covering one cycle.
    """
    path = pathlib.Path(curve.csv)
    try:
        with path.open(encoding='utf-8', newline='') as fh:
            rows = list(csv.reader(fh))
    except OSError as err:
        raise RotorModelError(f'engine.excitation.pressure.csv: cannot read {path} '
                              f'({err.strerror})') from None
    scale = parse_quantity(f'1 {curve.unit}', 'Pa', 'engine.excitation.pressure.unit')
    angle, pressure = [], []
    for number, row in enumerate(rows[1:], start=2):
        if not row or not ''.join(row).strip():
            continue
        try:
            angle.append(float(row[0]))
            pressure.append(float(row[1]) * scale)
        except (ValueError, IndexError):
            raise RotorModelError(f'{path}:{number}: need "crank angle deg, pressure", got '
                                  f'{",".join(row)!r}') from None
    span = 180.0 * strokes
    if len(angle) < 8 or max(angle) - min(angle) < 0.9 * span:
        covered = max(angle, default=0.0) - min(angle, default=0.0)
        raise RotorModelError(f'{path}: {len(angle)} rows over {covered:g} deg; need one '
                              f'{span:g} deg cycle')
    if min(pressure) < 0:
        raise RotorModelError(f'{path}: pressure {min(pressure):g} Pa below 0 (absolute '
                              'pressure expected)')
    return np.interp(np.degrees(cycle_angles(strokes)), angle, pressure, period=span)


def wiebe_pressure(wiebe: Wiebe, bore: float, stroke: float, con_rod: float) -> np.ndarray:
    """
    Cylinder pressure (Pa) on the four-stroke :func:`cycle_angles` from the Wiebe model.

    Compression from intake pressure at BDC (−180°), heat release, expansion
    to +180°; intake pressure over exhaust and intake strokes.
    """
    area = math.pi * bore ** 2 / 4.0
    clearance = area * stroke / (wiebe.compression_ratio - 1.0)
    theta = np.radians(np.arange(-180.0 * SAMPLES_PER_DEG, 180.0 * SAMPLES_PER_DEG + 1)
                       / SAMPLES_PER_DEG)
    s, _, _ = piston_kinematics(theta, stroke, con_rod)
    volume = clearance + area * s
    x = np.clip((theta - wiebe.start) / wiebe.duration, 0.0, None)
    burned = 1.0 - np.exp(-wiebe.a * x ** (wiebe.m + 1.0))
    heat = wiebe.heat_per_cycle * burned
    g = wiebe.gamma
    p = np.empty_like(theta)
    p[0] = wiebe.intake_pressure
    # Trapezoidal steps of dp = (γ−1)/V dQ − γ p/V dV, implicit in p: stable, 2nd order.
    for i in range(theta.size - 1):
        v_mid = 0.5 * (volume[i] + volume[i + 1])
        dq, dv = heat[i + 1] - heat[i], volume[i + 1] - volume[i]
        p[i + 1] = (p[i] * (1 - 0.5 * g * dv / v_mid) + (g - 1) * dq / v_mid) \
            / (1 + 0.5 * g * dv / v_mid)
    cycle = np.degrees(cycle_angles(4))
    out = np.full(cycle.size, wiebe.intake_pressure)
    wrapped = np.degrees(theta) % 720.0
    compression = cycle >= 540.0
    expansion = cycle <= 180.0
    out[compression] = np.interp(cycle[compression], wrapped[:theta.size // 2],
                                 p[:theta.size // 2])
    out[expansion] = np.interp(cycle[expansion], np.degrees(theta[theta.size // 2:]),
                               p[theta.size // 2:])
    return out


def firing_angles(excitation: EngineExcitation, cylinders: int, strokes: int) -> np.ndarray:
    """Crank angle (rad) of each cylinder's firing TDC, (cylinders,), in cylinder order."""
    interval = 2.0 * math.pi * (strokes / 2.0) / cylinders
    if excitation.firing_angles is not None:
        angles = np.asarray(excitation.firing_angles, dtype=float)
        if angles.size != cylinders:
            raise RotorModelError(f'engine.excitation.firing_angles: {angles.size} angles for '
                                  f'{cylinders} cylinders')
        return angles
    order = excitation.firing_order or list(range(1, cylinders + 1))
    if sorted(order) != list(range(1, cylinders + 1)):
        raise RotorModelError(f'engine.excitation.firing_order: {order} must name every '
                              f'cylinder 1..{cylinders} once')
    angles = np.empty(cylinders)
    for slot, cylinder in enumerate(order):
        angles[cylinder - 1] = slot * interval
    return angles


def cylinder_pressure(excitation: EngineExcitation, strokes: int) -> np.ndarray:
    """Cylinder pressure (Pa) over :func:`cycle_angles`; the crankcase pressure if none given."""
    if excitation.pressure is not None:
        return read_pressure_csv(excitation.pressure, strokes)
    if excitation.wiebe is not None:
        if strokes != 4:
            raise RotorModelError('engine.excitation.wiebe: the Wiebe cycle is four-stroke; '
                                  'give a pressure CSV for a two-stroke')
        return wiebe_pressure(excitation.wiebe, excitation.bore, excitation.stroke,
                              excitation.con_rod)
    return np.full(cycle_angles(strokes).size, excitation.crankcase_pressure)


def crank_torque(excitation: EngineExcitation, cylinders: int,
                 strokes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Engine torque over one cycle: (θ (n,) rad, gas (n,) N·m, inertia per Ω² (n,) N·m·s²).

    Sums every cylinder at its firing angle; total torque = gas + Ω²·inertia.
    """
    theta = cycle_angles(strokes)
    area = math.pi * excitation.bore ** 2 / 4.0
    pressure = cylinder_pressure(excitation, strokes)
    gas, inertia = np.zeros_like(theta), np.zeros_like(theta)
    span = theta.size
    for psi in firing_angles(excitation, cylinders, strokes):
        local = theta - psi
        _, ds, d2s = piston_kinematics(local, excitation.stroke, excitation.con_rod)
        shift = int(round(math.degrees(psi) * SAMPLES_PER_DEG)) % span
        gas += (np.roll(pressure, shift) - excitation.crankcase_pressure) * area * ds
        inertia += -excitation.reciprocating_mass * d2s * ds
    return theta, gas, inertia


def torque_harmonics(excitation: EngineExcitation, cylinders: int, strokes: int,
                     speeds_rad_s: ArrayLike, load: float = 1.0) -> dict[float, np.ndarray]:
    """
    Engine-order torque phasors: dict order -> (n_speed,) complex N·m (0-peak).

    ``speeds_rad_s`` crank speeds (n_speed,); ``load`` scales the gas torque
    (0 = inertia only, 1 = the given pressure curve). Orders are multiples of
    2/strokes up to ``excitation.max_order``; orders with |T| below 1e-9 of
    the largest at every speed are dropped (cancelled by the firing).
    """
    if load < 0:
        raise RotorModelError(f'load: {load} must be >= 0 (0 motoring, 1 full load)')
    speeds = np.atleast_1d(np.asarray(speeds_rad_s, dtype=float))
    theta, gas, inertia = crank_torque(excitation, cylinders, strokes)
    n = theta.size
    gas_c = 2.0 * np.fft.rfft(gas) / n
    inertia_c = 2.0 * np.fft.rfft(inertia) / n
    step = 2.0 / strokes
    count = int(math.floor(excitation.max_order / step + 1e-9))
    table = {k * step: load * gas_c[k] + inertia_c[k] * speeds ** 2 for k in range(1, count + 1)}
    largest = max(float(np.abs(v).max()) for v in table.values()) if table else 0.0
    return {o: v for o, v in table.items() if np.abs(v).max() > 1e-9 * largest}
