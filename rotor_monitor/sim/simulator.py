"""
Rig simulator: the measured signals of a 'true rig' synthesised from the FE model.

The true rig is the config's FE model with every stiffness scaled by
``1 + truth_perturb`` (natural frequencies move by about
``sqrt(1 + truth_perturb)``), so the monitor sees a rig that differs from its
prediction the way real rigs do. Its accelerometer signals are, at the
instantaneous speed Ω(t) of a :class:`SpeedProfile`:

* the steady-state response to the rotating unbalance of every disk
  (ISO 21940 balance grade: e·Ω_max = G) at 1x the disk's shaft speed,
  computed with :func:`rotor_model.forced.unbalance_response`;
* the steady-state response to engine-order excitation at each non-1x
  analysis order n: a fluctuating torque on the crank (and its reaction on
  the engine block) and a vertical shaking force on the block, of constant
  amplitude, at ω = nΩ (:func:`rotor_model.forced.harmonic_response`); with
  the config's ``engine.excitation`` the crank torque of each order and speed
  comes from :func:`rotor_model.engine_excitation.torque_harmonics` instead;
* broadband random excitation of the natural frequencies (each true-rig
  mode below 0.45 fs as a resonator driven by white noise, its frequency
  following the speed, amplitude scaled by the mode shape at the sensor);
* white sensor noise.

The harmonic responses are solved on a speed grid (``n_speeds`` points over
the profile's range) and interpolated; the time signals are built with
vectorised numpy (no per-sample Python loop). Everything random comes from
one ``numpy.random.Generator(seed)``, so a seed gives the same run.
:func:`run_frames` encodes a run through the DBC as CAN frames (100 Hz tach
frames per distinct shaft speed, accelerometer sample frames).
"""
from dataclasses import dataclass
import math
import re
from typing import Optional, Union

import can
import numpy as np
from rotor_model.assembly import build_model
from rotor_model.config import ConfigSource, load_config, RigConfig
from rotor_model.engine_excitation import torque_harmonics
from rotor_model.errors import RotorModelError
from rotor_model.forced import (
    harmonic_response,
    output_matrix,
    shaft_speed_ratio,
    SpeedTerms,
    Unbalance,
    unbalance_response,
)
from rotor_model.modal import modes
from rotor_model.results import Mode
from rotor_model.units import parse_quantity
from rotor_monitor.ingest.can_codec import ChannelMap, RigCodec
from scipy.signal import lfilter

RPM = 2.0 * math.pi / 60.0
TACH_PERIOD_S = 0.01
PROFILE_HELP = ('runup:FROM:TO:DURATION, coastdown:FROM:TO:DURATION or steady:RPM:DURATION '
                '(rpm, seconds), joined by commas, e.g. runup:1000:6000:60s')


@dataclass(frozen=True)
class SpeedProfile:
    """
    Piecewise-linear reference speed: breakpoints ``times_s`` (s) and ``rpm``.

    Arrays have shape (n_points,), times increasing from 0.
    """

    times_s: np.ndarray
    rpm: np.ndarray

    @classmethod
    def parse(cls, text: str) -> 'SpeedProfile':
        """Read a profile string (see PROFILE_HELP); RotorModelError says what is wrong."""
        times, speeds = [0.0], []
        for part in str(text).split(','):
            fields = [f.strip() for f in part.strip().split(':')]
            kind = fields[0].lower()
            want = {'runup': 4, 'coastdown': 4, 'steady': 3}.get(kind)
            if want is None or len(fields) != want:
                raise RotorModelError(f'profile segment {part.strip()!r}: expected {PROFILE_HELP}')
            path = f'profile segment {part.strip()!r}'
            values = [parse_quantity(_number(f), 'rpm', path) for f in fields[1:-1]]
            duration = parse_quantity(_number(fields[-1]), 's', path)
            if not duration > 0.0 or any(v < 0.0 for v in values):
                raise RotorModelError(f'{path}: durations must be > 0 s and speeds >= 0 rpm')
            start, end = (values[0], values[0]) if kind == 'steady' else values
            if kind == 'coastdown' and end > start or kind == 'runup' and end < start:
                raise RotorModelError(f'{path}: a {kind} goes from {start:g} to {end:g} rpm')
            if speeds and not math.isclose(speeds[-1], start):
                times.append(times[-1])
                speeds.append(start)
            elif not speeds:
                speeds.append(start)
            times.append(times[-1] + duration)
            speeds.append(end)
        return cls(np.array(times), np.array(speeds))

    @property
    def duration_s(self) -> float:
        """Return the profile length in s."""
        return float(self.times_s[-1])

    def speed_rad_s(self, t: Union[float, np.ndarray]) -> np.ndarray:
        """Return the reference speed (rad/s) at times ``t`` (s, any shape)."""
        return np.interp(t, self.times_s, self.rpm) * RPM

    def angle_rad(self, t: Union[float, np.ndarray]) -> np.ndarray:
        """Return the reference shaft angle (rad, unwrapped, 0 at t = 0) at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        omega = self.rpm * RPM
        dt = np.diff(self.times_s)
        at_points = np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * dt)])
        i = np.clip(np.searchsorted(self.times_s, t, side='right') - 1, 0,
                    self.times_s.size - 2)
        tau = t - self.times_s[i]
        span = np.where(dt[i] > 0, dt[i], 1.0)
        slope = np.where(dt[i] > 0, (omega[i + 1] - omega[i]) / span, 0.0)
        return at_points[i] + omega[i] * tau + 0.5 * slope * tau ** 2


def _number(text: str) -> str:
    """Put a space between a number and its unit ('60s' -> '60 s') for pint."""
    return re.sub(r'^([-+0-9.eE]+)([A-Za-z].*)$', r'\1 \2', text.strip())


@dataclass(frozen=True)
class Excitation:
    """
    Strength of the simulated excitation and noise.

    ``balance_grade_mm_s`` ISO 21940 grade G (mm/s) of every disk;
    ``engine_torque_nm`` torque amplitude per engine order (N·m);
    ``engine_force_n`` vertical block force per engine order (N);
    ``broadband_rms_m_s2`` RMS of each mode's random response at the sensor
    that moves most in it; ``noise_rms_m_s2`` white sensor noise RMS.
    """

    balance_grade_mm_s: float = 6.3
    engine_torque_nm: float = 5.0
    engine_force_n: float = 20.0
    broadband_rms_m_s2: float = 0.05
    noise_rms_m_s2: float = 0.02


@dataclass
class SimulatedRun:
    """
    One synthesised run of the true rig.

    ``t_s`` (n,) sample times from 0 (s), ``speed_rad_s`` (n,) reference
    speed, ``angle_rad`` (n,) reference angle, ``acceleration``
    (n, n_sensors) float32 in m/s^2 (columns = ``sensors``),
    ``sample_rate_hz``, ``profile``.

    ``truth_frequencies_hz`` natural frequencies of the true rig at the
    profile's start speed (flexible modes, ascending).
    """

    t_s: np.ndarray
    speed_rad_s: np.ndarray
    angle_rad: np.ndarray
    acceleration: np.ndarray
    sensors: tuple[str, ...]
    sample_rate_hz: float
    profile: SpeedProfile
    truth_frequencies_hz: np.ndarray


def tach_shafts(config: RigConfig) -> list[tuple[str, float]]:
    """
    Return the shafts that get a tach: the first shaft of each distinct speed ratio.

    List of (shaft name, speed ratio); the reference (ratio 1) first.
    """
    seen: dict[float, str] = {}
    for shaft in config.shafts:
        seen.setdefault(round(float(shaft.speed_ratio), 9), shaft.name)
    items = sorted(seen.items(), key=lambda kv: (kv[0] != 1.0, -abs(kv[0])))
    return [(name, ratio) for ratio, name in items]


def channel_map_for(config: RigConfig, accel_message: str = 'ACCEL_FD',
                    sample_rate_hz: float = 0.0) -> ChannelMap:
    """
    Return the ChannelMap of the simulated rig on config/rig.dbc.

    Tach shafts on TACH_1.., sensors on ``accel_message`` channel ids in
    config order. Raises RotorModelError when rig.dbc has too few frames.
    """
    shafts = tach_shafts(config)
    if len(shafts) > 4:
        raise RotorModelError(f'{len(shafts)} distinct shaft speeds, rig.dbc has 4 tach frames')
    if not config.sensors:
        raise RotorModelError('config has no sensors: add sensors (name, at, direction)')
    return ChannelMap.parse(
        [f'{name}=TACH_{i + 1}' for i, (name, _) in enumerate(shafts)],
        [f'{s.name}={accel_message}:{i}' for i, s in enumerate(config.sensors)],
        sample_rate_hz)


class RigSimulator:
    """
    Synthesise runs of the true rig of ``config`` (path, dict or RigConfig).

    ``truth_perturb`` fractional stiffness change of the true rig;
    ``sample_rate_hz`` accelerometer rate; ``excitation`` an Excitation;
    ``seed`` of the random parts; ``n_speeds`` points of the response grid;
    ``n_modes`` true-rig modes excited by the broadband input.
    """

    def __init__(self, config: RigConfig | ConfigSource, truth_perturb: float = 0.05,
                 sample_rate_hz: float = 4096.0, excitation: Excitation = Excitation(),
                 seed: int = 0, n_speeds: int = 300, n_modes: int = 16) -> None:
        self.config = config if isinstance(config, RigConfig) else load_config(config)
        if not truth_perturb > -1.0:
            raise RotorModelError(f'truth_perturb {truth_perturb!r}: must be > -100 %')
        if not sample_rate_hz > 0.0:
            raise RotorModelError(f'sample_rate {sample_rate_hz!r} Hz: must be > 0')
        self.truth_perturb = float(truth_perturb)
        self.sample_rate_hz = float(sample_rate_hz)
        self.excitation = excitation
        self.seed = seed
        self.n_speeds = int(n_speeds)
        self.n_modes = int(n_modes)
        self.truth = build_model(self.config)
        self.truth.K = (self.truth.K * (1.0 + self.truth_perturb)).tocsr()
        self.sensors = tuple(self.truth.sensor_names)
        if not self.sensors:
            raise RotorModelError('config has no sensors: add sensors (name, at, direction)')
        # (n_sensors, ndof): a sensor at a point of the block reads u + θ × r of its DOF.
        self.sensor_matrix = output_matrix(self.truth, self.sensors)
        self._modes: dict[float, list[Mode]] = {}  # flexible modes by speed (rad/s)

    def _unbalance_groups(self, omega_max: float) -> dict[float, list[Unbalance]]:
        """Disk unbalances grouped by |speed ratio|: {ratio: [Unbalance, ...]}."""
        eccentricity = self.excitation.balance_grade_mm_s * 1e-3 / omega_max
        shafts = {s.name: float(s.speed_ratio) for s in self.config.shafts}
        groups: dict[float, list[Unbalance]] = {}
        for disk in self.config.disks:
            shaft = disk.at.split('@', 1)[0].strip()
            if shaft in shafts and disk.mass > 0.0:
                groups.setdefault(abs(shafts[shaft]), []).append(
                    Unbalance(disk.at, disk.mass * eccentricity / abs(shafts[shaft])))
        return groups

    def _engine_force(self) -> Optional[np.ndarray]:
        """Engine-order load vector (ndof,) per unit amplitude, or None without an engine."""
        model, exc = self.truth, self.excitation
        force = np.zeros(model.ndof, dtype=complex)
        body_names = {b.name for b in self.config.bodies}
        crank = next((b for b in self.config.bearings if b.to in body_names), None)
        engine = self.config.engine
        typed = engine is None or engine.excitation is None
        # engine.excitation: unit torque here, scaled per order and speed in response_tables
        torque = exc.engine_torque_nm if typed else 1.0
        if crank is not None:
            force[model.dof(crank.at, 'rx')] += torque
            force[model.dof(crank.to, 'rx')] -= torque
            if typed:  # the typed amplitudes come with a vertical shaking force
                force[model.dof(crank.to, 'z')] += exc.engine_force_n
        elif self.config.shafts:
            force[model.dof(f'{self.config.shafts[-1].name}@end', 'rx')] += torque
        return force if np.any(force) else None

    def _engine_torques(self, omega: np.ndarray) -> Optional[dict[float, np.ndarray]]:
        """
        {order: (n,) complex N*m} of the config's engine.excitation at reference speeds ``omega``.

        None without one (the typed ``engine_torque_nm`` per order then drives the crank).
        """
        engine = self.config.engine
        if engine is None or engine.excitation is None:
            return None
        crank = next((b.at for b in self.config.bearings
                      if b.to in {body.name for body in self.config.bodies}),
                     f'{self.config.shafts[-1].name}@end')
        ratio = abs(shaft_speed_ratio(self.truth, crank))
        return torque_harmonics(engine.excitation, engine.cylinders, engine.strokes,
                                ratio * np.asarray(omega, dtype=float))

    def response_tables(self, rpm_grid: np.ndarray) -> dict[float, np.ndarray]:
        """
        Return {order: complex acceleration (n_grid, n_sensors) in m/s^2} on ``rpm_grid``.

        Order 1 (and each other shaft speed ratio) is the disk unbalance
        response; the other analysis orders the engine excitation.
        """
        omega = np.asarray(rpm_grid, dtype=float) * RPM
        model = self.truth
        tables: dict[float, np.ndarray] = {}
        for ratio, unbalances in self._unbalance_groups(omega.max()).items():
            x = unbalance_response(model, unbalances, omega, self.sensor_matrix)
            tables[ratio] = -((ratio * omega) ** 2)[:, None] * x
        force = self._engine_force()
        torques = self._engine_torques(omega)
        for order in self.config.analysis_orders:
            if force is None or order in tables:
                continue
            terms = SpeedTerms(model.G, model.Krd, omega)
            x = harmonic_response(model.M, model.C, model.K, force, order * omega,
                                  self.sensor_matrix, terms)
            if torques is not None:  # first principles: per-speed torque, not the typed one
                x = x * np.broadcast_to(torques.get(order, 0.0), omega.shape)[:, None]
            tables[order] = -((order * omega) ** 2)[:, None] * x
        return tables

    def synthesize(self, profile: SpeedProfile | str) -> SimulatedRun:
        """Return the SimulatedRun of ``profile`` (SpeedProfile or its string)."""
        if isinstance(profile, str):
            profile = SpeedProfile.parse(profile)
        fs = self.sample_rate_hz
        n = int(round(profile.duration_s * fs))
        t = np.arange(n) / fs
        speed = profile.speed_rad_s(t)
        angle = profile.angle_rad(t)
        lo, hi = float(profile.rpm.min()), float(profile.rpm.max())
        # about 2 rpm between grid speeds resolves a 1 %-damped critical at 1000 rpm
        count = int(np.clip((hi - lo) / 2.0, 3, self.n_speeds))
        grid = np.linspace(max(lo, 1.0), max(hi, lo + 1.0), count)
        rpm = speed / RPM
        rng = np.random.default_rng(self.seed)
        acceleration = np.zeros((n, len(self.sensors)))
        for order, table in self.response_tables(grid).items():
            phase = np.exp(1j * order * angle)
            for j in range(len(self.sensors)):
                amplitude = np.interp(rpm, grid, table[:, j].real) + \
                    1j * np.interp(rpm, grid, table[:, j].imag)
                acceleration[:, j] += np.real(amplitude * phase)
        acceleration += self._broadband(t, rpm, rng)
        acceleration += rng.normal(0.0, self.excitation.noise_rms_m_s2, acceleration.shape)
        start_modes = self._flexible_modes(rpm[0] * RPM if rpm.size else 0.0)
        return SimulatedRun(t, speed, angle, acceleration.astype(np.float32), self.sensors, fs,
                            profile, np.array([m.frequency_hz for m in start_modes]))

    def _flexible_modes(self, omega: float) -> list[Mode]:
        """Return the true-rig flexible modes below 0.45 fs at ``omega`` rad/s (memoised)."""
        key = round(float(omega), 6)
        if key not in self._modes:
            self._modes[key] = [
                m for m in modes(self.truth, key, count=self.n_modes)
                if not m.is_rigid and 0.0 < m.frequency_hz < 0.45 * self.sample_rate_hz]
        return self._modes[key]

    def _broadband(self, t: np.ndarray, rpm: np.ndarray, rng: np.random.Generator,
                   segment_s: float = 1.0) -> np.ndarray:
        """Resonator response of each true-rig mode to white noise, (n, n_sensors)."""
        out = np.zeros((t.size, len(self.sensors)))
        if self.excitation.broadband_rms_m_s2 <= 0.0 or t.size == 0:
            return out
        fs = self.sample_rate_hz
        edges = np.arange(0, t.size + 1, max(1, int(segment_s * fs)))
        if edges[-1] != t.size:
            edges = np.append(edges, t.size)
        knots = np.linspace(rpm.min(), rpm.max(), 5) if rpm.max() > rpm.min() else rpm[:1]
        per_knot = [self._flexible_modes(r * RPM) for r in knots]
        count = min(len(m) for m in per_knot)
        if count == 0:
            return out
        freq = np.array([[m.frequency_hz for m in ms[:count]] for ms in per_knot])
        zeta = np.array([[max(m.damping_ratio, 1e-3) for m in ms[:count]] for ms in per_knot])
        shape = np.abs(np.array([[self.sensor_matrix @ m.shape for m in ms[:count]]
                                 for ms in per_knot]))
        noise = rng.standard_normal((count, t.size))
        for r in range(count):
            zi = np.zeros(2)
            x = np.empty(t.size)
            for a, b in zip(edges[:-1], edges[1:]):
                mid = rpm[(a + b) // 2]
                f = np.interp(mid, knots, freq[:, r]) if knots.size > 1 else freq[0, r]
                z = np.interp(mid, knots, zeta[:, r]) if knots.size > 1 else zeta[0, r]
                pole = np.exp((-z + 1j * math.sqrt(1.0 - min(z, 0.99) ** 2))
                              * 2 * math.pi * f / fs)
                den = [1.0, -2.0 * pole.real, abs(pole) ** 2]
                x[a:b], zi = lfilter([1.0 - abs(pole)], den, noise[r, a:b], zi=zi)
            x *= self.excitation.broadband_rms_m_s2 / max(float(np.std(x)), 1e-30)
            weight = shape[:, r, :].mean(axis=0)
            out += x[:, None] * (weight / max(weight.max(), 1e-30))[None, :]
        return out


def run_frames(run: SimulatedRun, codec: RigCodec, start_time_s: float,
               config: RigConfig) -> list[can.Message]:
    """
    Encode ``run`` as python-can Messages in time order (timestamps start_time_s + t).

    Tach frames every 10 ms for each tach shaft of ``config`` (speed and angle
    scaled by its speed ratio), accelerometer frames of the codec's samples
    per frame, each sent at the time of its last sample.
    """
    frames = []
    duration = run.t_s[-1] if run.t_s.size else 0.0
    tach_t = np.arange(0.0, duration, TACH_PERIOD_S)
    tach_speed = run.profile.speed_rad_s(tach_t)
    tach_angle = run.profile.angle_rad(tach_t)
    for name, ratio in tach_shafts(config):
        for k in range(tach_t.size):
            frames.append(codec.tach_message(name, start_time_s + tach_t[k],
                                             ratio * tach_speed[k], ratio * tach_angle[k], k))
    for j, sensor in enumerate(run.sensors):
        spf = codec.samples_per_frame(sensor)
        n_frames = run.t_s.size // spf
        samples = run.acceleration[:n_frames * spf, j].reshape(n_frames, spf)
        stamps = start_time_s + run.t_s[spf - 1:n_frames * spf:spf]
        for k in range(n_frames):
            frames.append(codec.sample_message(sensor, stamps[k], k, samples[k]))
    frames.sort(key=lambda m: m.timestamp)
    return frames
