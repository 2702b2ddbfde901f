"""
Measured resonances from order tracks (no ROS).

A resonance is a peak of an order track (amplitude against speed) during a
run-up or a coast-down. The track is turned into displacement (acceleration
over (order * Omega)^2, the quantity of the API 684 Bode plot), so the
half-power bandwidth of an unbalance response is nearly unbiased. For each
peak: the critical speed N_c (parabolic peak), the half-power speeds N_1,
N_2 where the amplitude is peak / sqrt(2), and the amplification factor
AF = N_c / (N_2 - N_1) (API 684 half-power method); when only one side falls
to half power (a neighbouring mode or the end of the run) AF = N_c / (2 |N_side
- N_c|) and the method says 'one-sided'. The natural frequency is
order * N_c / 60.

Peaks seen on several sensors are merged (the clearest one kept) and the
run-up and coast-down passes combined (:func:`identify`). The pairing with
the predicted critical speeds is :mod:`rotor_monitor.analysis.resonance_pairing`.
"""
from collections.abc import Iterable
from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from rotor_model import api684
from rotor_model.pairing import DEFAULT_TOLERANCE_PCT
from rotor_model.results import CriticalSpeed
from rotor_monitor.analysis.order_store import displacement_amplitude, OrderTrackStore
from rotor_monitor.analysis.order_tracking import DIRECTIONS
from scipy.signal import find_peaks

PASSES = DIRECTIONS[:2]  # run-up and coast-down: the passes through the criticals


@dataclass(frozen=True)
class ResonanceConfig:
    """
    Peak picking on order tracks.

    ``prominence_db`` a peak must stand this far above its surroundings
    (dB of displacement); ``snr_db`` and this far above the track's median;
    ``edge_points`` how many track points it must be from either end;
    ``smooth_points`` moving-average length (track points) of the peak
    search (the half-power points use the raw track); ``band_points`` track
    points the half-power band must hold (narrower peaks are noise);
    ``scatter_ratio`` the prominence must exceed this many times the
    point-to-point scatter (dB) of the track around the peak (noise);
    ``max_phase_step_deg`` largest median phase step between neighbouring
    track points inside the half-power band (a resonance turns its phase
    smoothly by about 90 deg over the band); ``min_phase_change_deg``
    smallest phase swing across the half-power band of a peak with a
    tachometer phase reference (a single mode turns 90 deg between its
    half-power points; a hump of forced response or of another mode's
    broadband leakage into the order track barely turns; without a tach
    the test is skipped); ``leakage_db`` a peak this
    far below a peak of another order at the same speed is that order's
    leakage; ``merge_pct`` peaks of one order within this speed difference
    are one resonance; ``search_pct`` how far (%) a measured critical may be
    from its predicted one to be paired (never more than that critical's
    required separation margin); ``min_af`` smaller AF is critically damped
    (API 684: 2.5) and not reported as a critical.
    """

    prominence_db: float = 6.0
    snr_db: float = 6.0
    edge_points: int = 3
    smooth_points: int = 5
    band_points: int = 5
    leakage_db: float = 20.0
    scatter_ratio: float = 4.0
    max_phase_step_deg: float = 30.0
    min_phase_change_deg: float = 60.0
    merge_pct: float = 3.0
    search_pct: float = DEFAULT_TOLERANCE_PCT
    min_af: float = api684.MIN_AF_FOR_MARGIN


@dataclass
class HalfPower:
    """
    Half-power analysis of one peak: speeds in rpm, ``af`` (-), ``method``.

    ``method`` 'half-power' (both sides), 'one-sided' or 'unresolved'
    (neither side reaches half power; ``af`` NaN).
    """

    rpm: float
    amplitude: float
    low_rpm: float
    high_rpm: float
    af: float
    method: str


@dataclass
class MeasuredResonance:
    """
    One measured resonance (critical speed) on one order.

    ``rpm`` critical speed of the reference shaft (mean of the passes),
    ``frequency_hz`` = order * rpm / 60, ``amplification_factor`` (mean of
    the passes' finite values, NaN if none), ``displacement_m`` peak
    displacement amplitude (m) on ``channel`` (the sensor that shows it
    best), ``passes`` direction -> HalfPower, ``phase_change_deg`` phase swing
    between the half-power speeds (NaN without a phase), ``channels`` every
    sensor that shows it. A resonance :func:`compare` leaves unpaired gets
    its ``nearest`` predicted critical (CriticalSpeed or None),
    ``nearest_error_pct`` (100 (predicted - measured) / measured) and
    ``unmatched_reason``.
    """

    order: float
    rpm: float
    frequency_hz: float
    amplification_factor: float
    displacement_m: float
    channel: str
    method: str
    phase_change_deg: float = math.nan
    passes: dict[str, HalfPower] = field(default_factory=dict)
    channels: list[str] = field(default_factory=list)
    nearest: CriticalSpeed | None = None
    nearest_error_pct: float = math.nan
    unmatched_reason: str = ''

    def as_dict(self) -> dict[str, Any]:
        """Return the JSON record of summary.json."""
        near: dict[str, Any] = {}
        if self.unmatched_reason:
            n = self.nearest
            near = {'unmatched_reason': self.unmatched_reason,
                    'nearest_predicted': None if n is None else {
                        'order': n.order, 'mode_index': n.mode_index, 'rpm': n.rpm,
                        'family': n.family, 'whirl': n.whirl,
                        'error_pct': json_float(self.nearest_error_pct)}}
        return near | {
            'order': self.order, 'rpm': self.rpm, 'frequency_hz': self.frequency_hz,
            'amplification_factor': json_float(self.amplification_factor),
            'displacement_um': self.displacement_m * 1e6, 'channel': self.channel,
            'method': self.method, 'phase_change_deg': json_float(self.phase_change_deg),
            'channels': list(self.channels),
            'passes': {d: {'rpm': p.rpm, 'low_rpm': json_float(p.low_rpm),
                           'high_rpm': json_float(p.high_rpm), 'af': json_float(p.af),
                           'method': p.method} for d, p in self.passes.items()},
        }


def json_float(value: float | None) -> float | None:
    """Return ``value`` as a float, or None when it is None, NaN or inf (JSON has no NaN)."""
    return float(value) if value is not None and math.isfinite(value) else None


def _crossing(rpm: np.ndarray, amplitude: np.ndarray, peak: int, level: float,
              step: int) -> tuple[float, float]:
    """
    Walk from ``peak`` by ``step`` until the track falls below ``level``.

    Returns (speed of the crossing or NaN, speed where the walk stopped):
    it stops at a crossing, at the end of the track, or where the track
    rises into a neighbouring peak after falling below 0.8 of this one.
    """
    i = peak
    while 0 <= i + step < rpm.size:
        j = i + step
        after = j + step
        # Two points below half power: one noisy point does not end the band.
        if amplitude[j] < level and (not 0 <= after < rpm.size or amplitude[after] < level):
            t = (amplitude[i] - level) / (amplitude[i] - amplitude[j])
            return rpm[i] + t * (rpm[j] - rpm[i]), rpm[j]
        if amplitude[j] > amplitude[i] * 1.02 and amplitude[i] < amplitude[peak] * 0.8:
            return math.nan, rpm[i]   # rising into a neighbouring peak before half power
        i = j
    return math.nan, rpm[i]


def half_power(rpm: np.ndarray, amplitude: np.ndarray, peak: int) -> HalfPower:
    """
    Return the HalfPower of the peak at index ``peak`` of a track.

    ``rpm`` (k,) increasing speeds, ``amplitude`` (k,) positive (any unit
    proportional to displacement). The peak speed and amplitude are refined
    by a parabola through the three points around ``peak``. A one-sided
    estimate needs the other side to stop (track end or neighbouring peak)
    within three half-bands of the peak; a plateau leaves it unresolved.
    """
    n_c, a_max = float(rpm[peak]), float(amplitude[peak])
    if 0 < peak < rpm.size - 1:
        x, y = rpm[peak - 1:peak + 2], amplitude[peak - 1:peak + 2]
        c2, c1, c0 = np.polyfit(x - x[1], y, 2)
        if c2 < 0:
            shift = -c1 / (2 * c2)
            if abs(shift) <= max(x[2] - x[1], x[1] - x[0]):
                n_c, a_max = float(x[1] + shift), float(c0 - c1 * c1 / (4 * c2))
    level = a_max / math.sqrt(2.0)
    low, low_stop = _crossing(rpm, amplitude, peak, level, -1)
    high, high_stop = _crossing(rpm, amplitude, peak, level, +1)
    if math.isfinite(low) and math.isfinite(high) and high > low:
        return HalfPower(n_c, a_max, low, high, n_c / (high - low), 'half-power')
    side, stop = (low, high_stop) if math.isfinite(low) else (high, low_stop)
    if math.isfinite(side) and side != n_c and abs(stop - n_c) <= 3.0 * abs(side - n_c):
        return HalfPower(n_c, a_max, low, high, n_c / (2.0 * abs(n_c - side)), 'one-sided')
    return HalfPower(n_c, a_max, low, high, math.nan, 'unresolved')


def smooth(values: np.ndarray, points: int) -> np.ndarray:
    """Return the centred moving average (k,) of ``values`` over ``points`` (odd) samples."""
    points = max(1, int(points) | 1)
    if points == 1 or values.size < points:
        return np.asarray(values, dtype=np.float64)
    padded = np.pad(values, points // 2, mode='edge')
    return np.convolve(padded, np.full(points, 1.0 / points), mode='valid')


def track_peaks(rpm: ArrayLike, displacement: ArrayLike,
                config: ResonanceConfig = ResonanceConfig(),
                vector: np.ndarray | None = None) -> list[HalfPower]:
    """
    Return the HalfPower of every resonance peak of one track.

    ``rpm`` (k,) increasing, ``displacement`` (k,) m peak, ``vector``
    optional complex track (k,). Peaks are searched on the smoothed log
    track and need ``prominence_db``, ``snr_db`` over the median, a
    half-power band of ``band_points`` points and, with ``vector``, a phase
    that moves smoothly through the band (random vibration leaking into an
    order track has a random phase); AF below ``min_af`` is dropped.
    """
    rpm = np.asarray(rpm, dtype=np.float64)
    amp = np.maximum(np.asarray(displacement, dtype=np.float64), np.finfo(float).tiny)
    if rpm.size < 2 * config.edge_points + 1:
        return []
    raw = 20.0 * np.log10(amp)
    level = smooth(raw, config.smooth_points)
    idx, props = find_peaks(level, prominence=config.prominence_db)
    floor = np.median(level)
    found = []
    for i, prominence in zip(idx, props['prominences']):
        if not config.edge_points <= i < rpm.size - config.edge_points:
            continue
        if level[i] - floor < config.snr_db:
            continue
        # A coherent response is smooth point to point; a noise track scatters by ~5 dB.
        near = slice(max(i - 2 * config.smooth_points, 0), i + 2 * config.smooth_points + 1)
        if prominence < config.scatter_ratio * np.std(raw[near] - level[near]):
            continue
        peak = int(i + np.argmax(amp[max(i - 1, 0):i + 2]) - (1 if i > 0 else 0))
        hp = half_power(rpm, amp, peak)
        if hp.method == 'unresolved' or hp.af < config.min_af:
            continue
        half_band = 0.5 * hp.rpm / hp.af
        band = np.abs(rpm - hp.rpm) <= half_band
        if np.count_nonzero(band) < config.band_points:
            continue
        if vector is not None:
            steps = np.abs(np.angle(vector[band][1:] * np.conj(vector[band][:-1])))
            if np.degrees(np.median(steps)) > config.max_phase_step_deg:
                continue
        found.append(hp)
    return found


def _phase_change(rpm: np.ndarray, vector: np.ndarray, hp: HalfPower) -> float:
    """Phase swing (deg) of the complex track ``vector`` between the half-power speeds."""
    low = hp.low_rpm if math.isfinite(hp.low_rpm) else 2 * hp.rpm - hp.high_rpm
    high = hp.high_rpm if math.isfinite(hp.high_rpm) else 2 * hp.rpm - hp.low_rpm
    inside = (rpm >= low) & (rpm <= high)
    if inside.sum() < 2:
        return math.nan
    phase = np.unwrap(np.angle(vector[inside]))
    return float(np.degrees(abs(phase[-1] - phase[0])))


def identify(store: OrderTrackStore, config: ResonanceConfig = ResonanceConfig(),
             orders: Iterable[float] | None = None,
             channels: Iterable[str] | None = None) -> list[MeasuredResonance]:
    """
    Return the MeasuredResonance list (sorted by rpm) of an OrderTrackStore.

    Every order and channel of the store (or the given ``orders`` /
    ``channels``) is searched in the run-up and in the coast-down passes.
    """
    orders = [float(o) for o in (store.orders if orders is None else orders)]
    channels = tuple(store.channels if channels is None else channels)
    candidates = []
    for order in orders:
        for direction in PASSES:
            for channel in channels:
                rpm, amplitude, vector = store.track(order, channel, (direction,))
                if not rpm.size:
                    continue
                disp = displacement_amplitude(rpm, order, amplitude)
                floor = float(np.median(disp))
                for hp in track_peaks(rpm, disp, config, vector):
                    phase = _phase_change(rpm, vector, hp) \
                        if store.phase_references == {'tach'} else math.nan
                    acceleration = float(np.interp(hp.rpm, rpm, amplitude))
                    candidates.append(_Peak(order, direction, channel, hp, hp.amplitude / floor,
                                            phase, acceleration))
    # A hump still masks its own leakage into other orders, so the phase test comes after.
    kept = [c for c in candidates if not _is_leakage(c, candidates, config)
            and not c.phase < config.min_phase_change_deg]   # NaN (no tach): kept
    found = []
    for order in orders:
        found.extend(_merge(order, [c for c in kept if c.order == order], config.merge_pct))
    found.sort(key=lambda r: r.rpm)
    return found


@dataclass(frozen=True)
class _Peak:
    """
    One peak of one pass and sensor before merging.

    ``snr`` its displacement over the track's median (ratio), ``phase`` the
    phase swing (deg, NaN without a tach), ``acceleration`` the track's
    acceleration (m/s^2 peak) at the peak speed.
    """

    order: float
    direction: str
    channel: str
    hp: HalfPower
    snr: float
    phase: float
    acceleration: float


def _is_leakage(peak: _Peak, peaks: list[_Peak], config: ResonanceConfig) -> bool:
    """Return True when a much stronger peak of another order sits at the same speed."""
    for other in peaks:
        if other.order == peak.order or other.direction != peak.direction or \
                other.channel != peak.channel:
            continue
        if abs(other.hp.rpm / peak.hp.rpm - 1.0) * 100.0 <= config.merge_pct and \
                20.0 * math.log10(other.acceleration / max(peak.acceleration, 1e-300)) >= \
                config.leakage_db:
            return True
    return False


def _merge(order: float, peaks: list[_Peak], merge_pct: float) -> list[MeasuredResonance]:
    """
    Group one order's peaks into resonances.

    Resolved (half-power) peaks lead, clearest first. A peak joins a group
    within ``merge_pct`` of its lead, and a one-sided peak also anywhere
    inside the lead's half-power band: on that sensor the resonance did not
    fall to half power on one side, so its peak is the lead's resonance
    pulled by a neighbouring mode, not a mode of its own.
    """
    peaks = sorted(peaks, key=lambda c: (c.hp.method != 'half-power', -c.snr))
    groups: list[list[_Peak]] = []
    for cand in peaks:
        for group in groups:
            lead = group[0].hp
            shoulder = cand.hp.method == 'one-sided' and lead.method == 'half-power' and \
                lead.low_rpm <= cand.hp.rpm <= lead.high_rpm
            if abs(cand.hp.rpm / lead.rpm - 1.0) * 100.0 <= merge_pct or shoulder:
                group.append(cand)
                break
        else:
            groups.append([cand])
    out = []
    for group in groups:
        passes: dict[str, HalfPower] = {}
        for cand in group:
            passes.setdefault(cand.direction, cand.hp)  # the clearest peak of each pass
        rpm = float(np.mean([hp.rpm for hp in passes.values()]))
        afs = [hp.af for hp in passes.values() if math.isfinite(hp.af)]
        methods = {hp.method for hp in passes.values()}
        best = group[0]
        out.append(MeasuredResonance(
            order=order, rpm=rpm, frequency_hz=order * rpm / 60.0,
            amplification_factor=float(np.mean(afs)) if afs else math.nan,
            displacement_m=best.hp.amplitude, channel=best.channel,
            method='half-power' if methods == {'half-power'} else 'one-sided',
            phase_change_deg=best.phase, passes=passes,
            channels=sorted({c.channel for c in group})))
    return out
