"""
Measured resonances from order tracks, paired with the predicted critical speeds (no ROS).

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
run-up and coast-down passes combined. :func:`compare` pairs them with the
predicted critical speeds through the shared :func:`rotor_model.pairing.pair`
(one resonance per critical, the same order, within the tolerance: the
smaller of ``search_pct`` and the critical's own API 684 separation margin)
and gives the model error, the predicted and measured AF and the API 684
separation margins of the measured criticals; every other resonance is
listed with its nearest prediction. :func:`prediction_covering` extends the
prediction to the speeds a run reached.
"""
from dataclasses import dataclass, field
import math

import numpy as np
from rotor_model import api684
from rotor_model.pairing import DEFAULT_TOLERANCE_PCT, pair
from rotor_model.results import CriticalSpeed
from rotor_monitor.analysis.order_store import displacement_amplitude
from scipy.signal import find_peaks

PASSES = ('run-up', 'coast-down')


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
    smoothly by about 90 deg over the band); ``leakage_db`` a peak this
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
    passes: dict = field(default_factory=dict)
    channels: list = field(default_factory=list)
    nearest: object = None
    nearest_error_pct: float = math.nan
    unmatched_reason: str = ''

    def as_dict(self):
        """Return the JSON record of summary.json."""
        near = {}
        if self.unmatched_reason:
            n = self.nearest
            near = {'unmatched_reason': self.unmatched_reason,
                    'nearest_predicted': None if n is None else {
                        'order': n.order, 'mode_index': n.mode_index, 'rpm': n.rpm,
                        'family': n.family, 'whirl': n.whirl,
                        'error_pct': _finite(self.nearest_error_pct)}}
        return near | {
            'order': self.order, 'rpm': self.rpm, 'frequency_hz': self.frequency_hz,
            'amplification_factor': _finite(self.amplification_factor),
            'displacement_um': self.displacement_m * 1e6, 'channel': self.channel,
            'method': self.method, 'phase_change_deg': _finite(self.phase_change_deg),
            'channels': list(self.channels),
            'passes': {d: {'rpm': p.rpm, 'low_rpm': _finite(p.low_rpm),
                           'high_rpm': _finite(p.high_rpm), 'af': _finite(p.af),
                           'method': p.method} for d, p in self.passes.items()},
        }


def _finite(value):
    """Return ``value`` or None when it is NaN/inf (JSON has no NaN)."""
    return float(value) if value is not None and math.isfinite(value) else None


def _crossing(rpm, amplitude, peak, level, step):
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


def half_power(rpm, amplitude, peak):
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


def smooth(values, points):
    """Return the centred moving average (k,) of ``values`` over ``points`` (odd) samples."""
    points = max(1, int(points) | 1)
    if points == 1 or values.size < points:
        return np.asarray(values, dtype=np.float64)
    padded = np.pad(values, points // 2, mode='edge')
    return np.convolve(padded, np.full(points, 1.0 / points), mode='valid')


def track_peaks(rpm, displacement, config=ResonanceConfig(), vector=None):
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


def _phase_change(rpm, vector, hp):
    """Phase swing (deg) of the complex track ``vector`` between the half-power speeds."""
    low = hp.low_rpm if math.isfinite(hp.low_rpm) else 2 * hp.rpm - hp.high_rpm
    high = hp.high_rpm if math.isfinite(hp.high_rpm) else 2 * hp.rpm - hp.low_rpm
    inside = (rpm >= low) & (rpm <= high)
    if inside.sum() < 2:
        return math.nan
    phase = np.unwrap(np.angle(vector[inside]))
    return float(np.degrees(abs(phase[-1] - phase[0])))


def identify(store, config=ResonanceConfig(), orders=None, channels=None):
    """
    Return the MeasuredResonance list (sorted by rpm) of an OrderTrackStore.

    Every order and channel of the store (or the given ``orders`` /
    ``channels``) is searched in the run-up and in the coast-down passes.
    """
    orders = store.orders if orders is None else orders
    channels = store.channels if channels is None else channels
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
                    candidates.append((float(order), direction, channel, hp, hp.amplitude / floor,
                                       phase, acceleration))
    kept = [c for c in candidates if not _is_leakage(c, candidates, config)]
    found = []
    for order in orders:
        found.extend(_merge(float(order), [c[1:6] for c in kept if c[0] == float(order)],
                            config.merge_pct))
    found.sort(key=lambda r: r.rpm)
    return found


def _is_leakage(candidate, candidates, config):
    """Return True when a much stronger peak of another order sits at the same speed."""
    order, direction, channel, hp = candidate[:4]
    for other in candidates:
        if other[0] == order or other[1] != direction or other[2] != channel:
            continue
        if abs(other[3].rpm / hp.rpm - 1.0) * 100.0 <= config.merge_pct and \
                20.0 * math.log10(other[6] / max(candidate[6], 1e-300)) >= config.leakage_db:
            return True
    return False


def _merge(order, candidates, merge_pct):
    """
    Group one order's peaks (direction, channel, HalfPower, snr, phase) into resonances.

    Resolved (half-power) peaks lead, clearest first. A peak joins a group
    within ``merge_pct`` of its lead, and a one-sided peak also anywhere
    inside the lead's half-power band: on that sensor the resonance did not
    fall to half power on one side, so its peak is the lead's resonance
    pulled by a neighbouring mode, not a mode of its own.
    """
    candidates = sorted(candidates, key=lambda c: (c[2].method != 'half-power', -c[3]))
    groups = []
    for cand in candidates:
        for group in groups:
            lead = group[0][2]
            shoulder = cand[2].method == 'one-sided' and lead.method == 'half-power' and \
                lead.low_rpm <= cand[2].rpm <= lead.high_rpm
            if abs(cand[2].rpm / lead.rpm - 1.0) * 100.0 <= merge_pct or shoulder:
                group.append(cand)
                break
        else:
            groups.append([cand])
    out = []
    for group in groups:
        best = {}
        for direction, channel, hp, snr, phase in group:
            best.setdefault(direction, (channel, hp, snr, phase))
        passes = {d: v[1] for d, v in best.items()}
        rpm = float(np.mean([hp.rpm for hp in passes.values()]))
        afs = [hp.af for hp in passes.values() if math.isfinite(hp.af)]
        methods = {hp.method for hp in passes.values()}
        channel, hp, _, phase = group[0][1], group[0][2], group[0][3], group[0][4]
        out.append(MeasuredResonance(
            order=order, rpm=rpm, frequency_hz=order * rpm / 60.0,
            amplification_factor=float(np.mean(afs)) if afs else math.nan,
            displacement_m=hp.amplitude, channel=channel,
            method='half-power' if methods == {'half-power'} else 'one-sided',
            phase_change_deg=phase, passes=passes,
            channels=sorted({c[1] for c in group})))
    return out


@dataclass
class CriticalSpeedComparison:
    """
    One predicted critical speed against its measured resonance.

    ``status`` 'matched', 'not reached' (outside the measured speed range)
    or 'not observed'; ``error_pct`` model error 100 (predicted - measured)
    / measured; margins (API 684) of the measured critical against the
    operating range, the required one from the measured AF;
    ``time_within_margin_s`` how long the run stayed inside that margin.
    """

    predicted: CriticalSpeed
    measured: MeasuredResonance | None
    status: str
    error_pct: float = math.nan
    required_margin_pct: float = math.nan
    actual_margin_pct: float = math.nan
    time_within_margin_s: float = math.nan

    @property
    def margin_ok(self):
        """Return True when the measured critical keeps its API 684 separation margin."""
        return bool(self.actual_margin_pct >= self.required_margin_pct) \
            if math.isfinite(self.actual_margin_pct) else None

    def as_dict(self):
        """Return the JSON record of summary.json."""
        p, m = self.predicted, self.measured
        return {
            'status': self.status, 'order': p.order, 'mode_index': p.mode_index,
            'family': p.family, 'whirl': p.whirl,
            'predicted_rpm': p.rpm, 'predicted_frequency_hz': p.frequency_hz,
            'predicted_af': _finite(p.amplification_factor),
            'measured_rpm': m.rpm if m else None,
            'measured_frequency_hz': m.frequency_hz if m else None,
            'measured_af': _finite(m.amplification_factor) if m else None,
            'error_pct': _finite(self.error_pct),
            'required_margin_pct': _finite(self.required_margin_pct),
            'actual_margin_pct': _finite(self.actual_margin_pct),
            'margin_ok': self.margin_ok,
            'time_within_margin_s': _finite(self.time_within_margin_s),
        }


def search_tolerance_pct(critical_speeds: list, search_pct: float) -> np.ndarray:
    """
    Return the pairing tolerance (%) of each predicted critical speed, (n,).

    ``search_pct`` capped by the critical's own API 684 required separation
    margin (a resonance farther away than that margin is not that critical:
    the margin is what the model is trusted to). A critically damped mode
    (no margin required) keeps ``search_pct``.
    """
    margins = np.array([c.required_margin_pct for c in critical_speeds], dtype=float)
    capped = np.where(np.isfinite(margins) & (margins > 0), margins, search_pct)
    return np.minimum(capped, search_pct)


def compare(measured: list, critical_speeds: list, operating_range_rpm: tuple,
            measured_range_rpm: tuple, config: ResonanceConfig = ResonanceConfig(),
            time_at_speed=None) -> tuple:
    """
    Pair measured resonances with predicted critical speeds of the same order.

    ``measured`` MeasuredResonance list; ``critical_speeds`` list of
    rotor_model.results.CriticalSpeed; ``operating_range_rpm`` (min, max);
    ``measured_range_rpm`` (low, high) speeds the run covered;
    ``time_at_speed`` optional callable(low_rpm, high_rpm) -> seconds the run
    spent in that band. Returns (CriticalSpeedComparison list in predicted
    order, unpaired MeasuredResonance list, each with its nearest prediction
    of the same order and the reason it is unpaired). A resonance that no
    critical of its order explains, at the speed of another order's paired
    resonance (within ``merge_pct``), is that one's leakage: its
    ``unmatched_reason`` says so and it is not returned as unpaired.
    """
    op_min, op_max = operating_range_rpm
    pairing = pair([m.rpm for m in measured], [c.rpm for c in critical_speeds],
                   search_tolerance_pct(critical_speeds, config.search_pct),
                   measured_group=[float(m.order) for m in measured],
                   predicted_group=[float(c.order) for c in critical_speeds])
    pairs = {p.predicted: p.measured for p in pairing.pairs}
    leakage = set()
    for lost in pairing.unmatched:
        m = measured[lost.measured]
        m.nearest = None if lost.nearest is None else critical_speeds[lost.nearest]
        m.nearest_error_pct, m.unmatched_reason = lost.error_pct, lost.reason
        source = _leakage_source(m, [measured[j] for j in pairs.values()], config.merge_pct)
        if source is not None and 'pairs better' not in lost.reason:
            leakage.add(lost.measured)
            m.unmatched_reason = (f'leakage of the {source.order:g}x resonance at '
                                  f'{source.rpm:.0f} rpm ({lost.reason})')
    rows = []
    low, high = measured_range_rpm
    for i, crit in enumerate(critical_speeds):
        if i not in pairs:
            reached = low <= crit.rpm <= high
            rows.append(CriticalSpeedComparison(crit, None,
                                                'not observed' if reached else 'not reached'))
            continue
        m = measured[pairs[i]]
        af = m.amplification_factor if math.isfinite(m.amplification_factor) \
            else crit.amplification_factor
        required = api684.required_margin_pct(af, m.rpm, op_min, op_max)
        dwell = math.nan
        if time_at_speed is not None:
            dwell = time_at_speed(m.rpm * (1 - required / 100.0), m.rpm * (1 + required / 100.0))
        rows.append(CriticalSpeedComparison(
            crit, m, 'matched', 100.0 * (crit.rpm - m.rpm) / m.rpm, required,
            api684.actual_margin_pct(m.rpm, op_min, op_max), dwell))
    used = set(pairs.values()) | leakage
    return rows, [m for j, m in enumerate(measured) if j not in used]


def _leakage_source(resonance: MeasuredResonance, paired: list, merge_pct: float):
    """
    Return the paired resonance of another order at the same speed, or None.

    A resonance no critical of its own order explains, at the speed where
    another order's resonance is paired with its critical, is that
    resonance's response leaking into this order's track.
    """
    for other in paired:
        if other.order != resonance.order and \
                abs(other.rpm / resonance.rpm - 1.0) * 100.0 <= merge_pct:
            return other
    return None


def calibration_document(measured: list, comparisons=(), rig: str = '',
                         source: str = '') -> dict:
    """
    Return the measured-frequencies document ``rotor-model calibrate --measured`` reads.

    ``{speed_rpm, measured: [{frequency_hz, model_hz, mode_index, family?,
    orders, rpm, amplification_factor}], unmatched: [...]}``. Only resonances
    :func:`compare` paired with a predicted critical (``comparisons``,
    CriticalSpeedComparison list) are fitted, one entry per predicted mode:
    the same mode crossed by several orders is averaged, ``model_hz`` the
    mean predicted natural frequency at those crossings (calibrate pairs each
    entry with that mode, not with whatever mode is nearest), ``family`` the
    mode's (omitted for rigid). ``unmatched`` lists the other resonances
    (``measured``, MeasuredResonance list) with their nearest prediction; the
    calibration never reads them. ``speed_rpm`` the median paired critical
    speed (the calibration solves the model there).
    """
    by_mode = {}
    for c in comparisons:
        if c.measured is not None:
            by_mode.setdefault(c.predicted.mode_index, []).append(c)
    entries = []
    for index, rows in by_mode.items():
        found = [c.measured for c in rows]
        afs = [m.amplification_factor for m in found if math.isfinite(m.amplification_factor)]
        entry = {'frequency_hz': float(np.mean([m.frequency_hz for m in found])),
                 'model_hz': float(np.mean([c.predicted.frequency_hz for c in rows])),
                 'mode_index': int(index),
                 'orders': [float(m.order) for m in found],
                 'rpm': [float(m.rpm) for m in found],
                 'amplification_factor': float(np.mean(afs)) if afs else None}
        if rows[0].predicted.family != 'rigid':
            entry['family'] = rows[0].predicted.family
        entries.append(entry)
    entries.sort(key=lambda e: e['frequency_hz'])
    paired = {id(c.measured) for c in comparisons if c.measured is not None}
    unmatched = []
    for m in measured:
        if id(m) in paired:
            continue
        near = m.nearest
        unmatched.append({'frequency_hz': float(m.frequency_hz), 'order': float(m.order),
                          'rpm': float(m.rpm), 'reason': m.unmatched_reason or 'not paired',
                          'nearest_mode_index': None if near is None else int(near.mode_index),
                          'nearest_rpm': None if near is None else float(near.rpm)})
    rpms = [rpm for e in entries for rpm in e['rpm']]
    doc = {'speed_rpm': float(np.median(rpms)) if rpms else 0.0, 'measured': entries}
    if unmatched:
        doc['unmatched'] = unmatched
    if rig:
        doc['rig'] = rig
    if source:
        doc['source'] = source
    return doc


def prediction_covering(prediction, rig, speed_range_rpm: tuple, n_modes: int):
    """
    Return a Prediction whose Campbell grid covers the speeds a run reached.

    ``prediction`` the Prediction the run was monitored with; ``rig`` its
    RigConfig; ``speed_range_rpm`` (low, high) reference-shaft rpm the run
    covered; ``n_modes`` tracked modes at the least. A resonance above the
    grid, or above the highest tracked mode, has no predicted critical to
    pair with: when the run went above the grid, or its highest order at
    its top speed above the tracked modes, the Campbell diagram is solved
    again from 0 to 10 % above the larger of the run's top speed and the
    grid's, with no coarser a speed step and as many modes as reach 10 %
    above the highest order's frequency at the run's top speed; otherwise
    ``prediction`` itself is returned. The
    new one passes the model/* message codecs like the live one.
    """
    from rotor_model.assembly import build_model
    from rotor_model.modal import modes
    from rotor_monitor.analysis.prediction import as_received, compute_prediction, RPM_PER_RAD_S
    camp = prediction.campbell
    grid = np.asarray(camp.speeds_rpm, dtype=float)
    top, high = float(np.max(grid)), float(speed_range_rpm[1])
    need_hz = 1.1 * max(camp.orders, default=1.0) * high / 60.0
    tracked_hz = max((float(np.min(m.frequency_hz)) for m in camp.modes), default=0.0)
    if not high > top and tracked_hz >= need_hz:
        return prediction
    new_top = 1.1 * max(high, top)
    model = build_model(rig)
    count = max(int(n_modes), len(camp.modes))
    while True:
        found = modes(model, speed=high / RPM_PER_RAD_S, count=min(count, model.ndof))
        if found[-1].frequency_hz >= need_hz or count >= model.ndof:
            break
        count *= 2
    count = max(int(n_modes), 1 + sum(m.frequency_hz < need_hz for m in found))
    step = top / max(grid.size - 1, 1)
    extended = compute_prediction(rig, (0.0, new_top), n_modes=count,
                                  n_speeds=int(math.ceil(new_top / step)) + 1)
    return as_received(extended)
