"""
Helpers several test modules share: rigs, codecs, CAN traffic, predictions, .rrd reading.

Test modules import these with ``from helpers import ...`` (pytest puts test/ on the path),
never from one another, so running one test file does not collect another's tests. Nothing
here imports ROS: the helpers of the tests on DDS (rclpy) are in ``ros_helpers.py``.
"""
from dataclasses import dataclass
import math
import os

import can
import numpy as np
from rerun.chunk import RrdReader
from rotor_model.assembly import build_model
from rotor_model.config import load_config
from rotor_model.modal import modes
from rotor_model.results import CampbellResult, CriticalSpeed, TrackedMode
from rotor_monitor.alarms import ModelDriftConfig
from rotor_monitor.analysis.comparator import Comparator, ComparatorConfig
from rotor_monitor.analysis.dsp import SpectrumConfig
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.can_codec import ChannelMap, RigCodec
from rotor_monitor.offline.replay import ReplaySettings
from rotor_monitor.records import Prediction, SpeedSample, VibrationBlock
from rotor_monitor.ros.bag_writer import BagRecorder
from rotor_monitor.shipped import config_path
from scipy import signal

S = 1_000_000_000       # ns per s
RAD_S_PER_RPM = 2 * np.pi / 60
FRAME_FS = 4096.0       # Hz: the sample rate of the frames sample_frames makes

# The replay tests: simulator runs of the example rig's 'true rig' (every stiffness
# +5 %) at 2 kHz, stamped from 2026-01-01T00:00:00Z, in 1024-sample blocks.
REPLAY_CONFIG = config_path('example_rig.yaml')
REPLAY_PERTURB = 0.05
REPLAY_FS = 2048.0
START_NS = 1_767_225_600 * 1_000_000_000
REPLAY_BLOCK = 1024
# A smaller FFT than the node default keeps the test quick at 2 kHz; the alarm logic is the same.
REPLAY_SETTINGS = ReplaySettings(
    comparator=ComparatorConfig(spectrum=SpectrumConfig(nperseg=2048)), progress=False)

DBC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                   'config', 'rig.dbc')


def make_codec(vibration=('de_y=ACCEL_FD:0', 'de_z=ACCEL_FD:1', 'nde_y=ACCEL:0'), rate=0.0):
    """Codec over rig.dbc with two shafts and three accelerometers."""
    channel_map = ChannelMap.parse(['engine=TACH_1', 'dyno=TACH_2'], list(vibration), rate)
    return RigCodec.from_file(DBC, channel_map)


def sample_frames(codec, n_frames, sensor='de_y', t_first=100.0, latency=None):
    """
    Frames of a 7 Hz sine on ``sensor``; return (messages, samples (n_frames*spf,)).

    The last sample of frame k is taken at t_first + ((k+1)*spf - 1)/FRAME_FS and the
    frame arrives ``latency`` (s, array or None) later; spf is the sensor's
    samples per frame.
    """
    spf = codec.samples_per_frame(sensor)
    t = t_first + np.arange(n_frames * spf) / FRAME_FS
    samples = 10.0 * np.sin(2 * np.pi * 7.0 * t)
    delay = np.zeros(n_frames) if latency is None else latency
    msgs = [codec.sample_message(sensor, t[(k + 1) * spf - 1] + delay[k], k,
                                 samples[k * spf:(k + 1) * spf]) for k in range(n_frames)]
    return msgs, samples


def traffic(n_frames=120, sensor='de_y'):
    """Accelerometer frames (de_y: CAN FD) interleaved with 100 Hz engine tach frames."""
    codec = make_codec(('de_y=ACCEL_FD:0', 'nde_y=ACCEL:0'))
    start = 1_765_000_000.25
    msgs, _ = sample_frames(codec, n_frames, sensor, t_first=start)
    tach = [codec.tach_message('engine', start + 0.01 * k, 100.0 + k, 0.1 * k, k)
            for k in range(int((msgs[-1].timestamp - start) * 100))]
    return codec, sorted(msgs + tach, key=lambda m: m.timestamp)


LOG_SUFFIXES = ('.log', '.asc', '.blf', '.trc')


def write_logs(root, msgs):
    """
    Write ``msgs`` as one CAN log per format in ``root``; return {suffix: path}.

    PCAN .trc holds classic frames only, so its file leaves the FD frames out.
    """
    paths = {}
    for suffix in LOG_SUFFIXES:
        paths[suffix] = root / f'run{suffix}'
        with can.Logger(str(paths[suffix])) as logger:
            for msg in msgs if suffix != '.trc' else [m for m in msgs if not m.is_fd]:
                logger.on_message_received(msg)
    return paths


def assembled(codec, items):
    """Blocks and speed samples the ingest makes of ``items`` (frames or records)."""
    assembler = BlockAssembler(codec, block_size=512)
    out = []
    for item in items:
        out += assembler.feed(item) if isinstance(item, can.Message) else [item]
    return out + assembler.flush()


def same_records(a, b):
    """Assert two record lists carry the same stamps, names and values (in stamp order)."""
    def key(record):
        return type(record).__name__, record.stamp_ns
    a, b = sorted(a, key=key), sorted(b, key=key)
    assert [type(r) for r in a] == [type(r) for r in b]
    for x, y in zip(a, b):
        assert abs(x.stamp_ns - y.stamp_ns) <= 1000
        if isinstance(x, VibrationBlock):
            assert x.channels == y.channels and x.sample_rate_hz == y.sample_rate_hz
            np.testing.assert_array_equal(x.samples, y.samples)
        else:
            assert x.names == y.names
            np.testing.assert_allclose(x.velocity_rad_s, y.velocity_rad_s)


def critical(rpm=3000.0, margin=10.0, mode=0, order=1.0):
    """Return a CriticalSpeed at ``rpm`` with an API 684 margin of ``margin`` %."""
    return CriticalSpeed(rpm, order, mode, rpm * order / 60, 'lateral', 'forward', 0.03, 16.7,
                         margin, 20.0)


def sample_prediction(f_mode=48.0):
    """Return a one-mode prediction (flat Campbell line at f_mode) and its 1x critical speed."""
    speeds = np.array([0.0, 6000.0])
    mode = TrackedMode(0, 'lateral', 'forward', np.full(2, f_mode), np.full(2, 0.02))
    cs = [critical(rpm=f_mode * 60.0)]
    return Prediction(cs, CampbellResult(speeds, [mode], [1.0], cs, (600.0, 1800.0)), 'test')


def resonance_blocks(f_n, seconds, rpm, fs=5120.0, block=1024, seed=0, start_s=0.0):
    """Yield (speed sample, vibration block) pairs: noise through a resonator + a 1x sine."""
    rng = np.random.default_rng(seed)
    b, a = signal.iirpeak(f_n, 20.0, fs)  # damping ratio 2.5 %
    n_total = int(seconds * fs)
    x = signal.lfilter(b, a, rng.standard_normal(n_total)) * 5.0
    t = start_s + np.arange(n_total) / fs
    x += 0.2 * np.cos(2 * np.pi * rpm / 60 * t)
    samples = np.column_stack([x, 0.5 * x]).astype(np.float32)
    for k in range(0, n_total - block + 1, block):
        stamp = int(round(t[k] * S))
        yield (SpeedSample(stamp, ('engine',), np.array([rpm * RAD_S_PER_RPM])),
               VibrationBlock(stamp, fs, ('de_y', 'de_z'), samples[k:k + block]))


def overhung_doc(torsion_k=1e5, operating_range=True):
    """Overhung disk on a stiff-supported shaft: forward whirl rises through a torsional mode."""
    doc = {
        'rig': 'overhung',
        'materials': {'steel': {'E': 2.1e11, 'G': 8.1e10, 'density': 7800.0}},
        'shafts': [{'name': 's', 'material': 'steel',
                    'sections': [{'length': 0.5, 'outer_diameter': 0.03, 'elements': 8}]}],
        'disks': [{'name': 'd', 'at': 's@end', 'mass': 8.0, 'polar_inertia': 0.16,
                   'diametral_inertia': 0.08}],
        'bearings': [{'name': 'b1', 'at': 's@start', 'k': {'yy': 1e9, 'zz': 1e9, 'xx': 1e9,
                                                           'tilt': 1e7, 'torsion': torsion_k}},
                     {'name': 'b2', 'at': 's@0.1', 'k': {'yy': 1e9, 'zz': 1e9}}],
        'orders': [1, 2],
    }
    if operating_range:
        doc['operating_range'] = {'min': '1000 rpm', 'max': '8000 rpm'}
    return doc


def read_rrd(path):
    """Return {entity path: [record batches]} of the first recording in an .rrd file."""
    entities = {}
    for chunk in RrdReader(path).stream():
        entities.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return entities


def rows(batches, name):
    """Return every row of one component column as a list of instances (python values)."""
    return [row for b in batches if name in b.schema.names for row in b.column(name).to_pylist()
            if row is not None]


# A small two-shaft FE driveline with a 15 deg U-joint (test_ujoint_*).
SMALL = {
    'rig': 'two-shaft U-joint driveline',
    'materials': {'steel': {'E': 205e9, 'G': 79e9, 'density': 7850.0}},
    'shafts': [
        {'name': 'drive', 'material': 'steel',
         'sections': [{'length': '200 mm', 'outer_diameter': '30 mm', 'elements': 2}]},
        {'name': 'driven', 'material': 'steel',
         'sections': [{'length': '300 mm', 'outer_diameter': '25 mm', 'elements': 2}]},
    ],
    'disks': [
        {'name': 'motor', 'at': 'drive@start', 'mass': '5 kg', 'polar_inertia': '0.05 kg*m^2'},
        {'name': 'load', 'at': 'driven@end', 'mass': '3 kg', 'polar_inertia': '0.02 kg*m^2'},
        {'name': 'yoke_in', 'at': 'drive@end', 'mass': '0.5 kg', 'polar_inertia': '2e-3 kg*m^2'},
        {'name': 'yoke_out', 'at': 'driven@start', 'mass': '0.5 kg',
         'polar_inertia': '2e-3 kg*m^2'},
    ],
    'bearings': [
        {'name': 'b1', 'at': 'drive@start',
         'k': {'yy': 1e7, 'zz': 1e7, 'xx': 1e7, 'torsion': 2000.0},
         'c': {'yy': 200.0, 'zz': 200.0, 'xx': 200.0, 'torsion': 5.0}},
        {'name': 'b2', 'at': 'drive@end', 'k': {'yy': 1e7, 'zz': 1e7},
         'c': {'yy': 200.0, 'zz': 200.0}},
        {'name': 'b3', 'at': 'driven@end', 'k': {'yy': 1e7, 'zz': 1e7, 'xx': 1e7},
         'c': {'yy': 200.0, 'zz': 200.0, 'xx': 200.0, 'torsion': 0.5}},
    ],
    'couplings': [
        {'name': 'uj', 'between': ['drive@end', 'driven@start'], 'model': 'ujoint',
         'misalignment_angle': '15 deg', 'phase': '0 deg',
         'geometry': {'torsional': '2e4 N*m/rad'}, 'damping': {'torsional': 2.0}},
    ],
}


def records(run, gap_s=None, flat=None):
    """
    Return the run as time-ordered SpeedSample (100 Hz, tach angle) / VibrationBlock records.

    ``gap_s`` (start, end) drops the blocks starting inside; ``flat``
    (channel index, start, end) flat-lines one sensor there (a dropout).
    """
    items = []
    tach_t = np.arange(0.0, run.t_s[-1], 0.01)
    speed = run.profile.speed_rad_s(tach_t)
    angle = run.profile.angle_rad(tach_t) % (2 * math.pi)
    for t, w, a in zip(tach_t, speed, angle):
        stamp = START_NS + int(round(t * 1e9))
        items.append(SpeedSample(stamp, ('xhd',), np.array([w]), np.array([a])))
    for start in range(0, run.t_s.size - REPLAY_BLOCK + 1, REPLAY_BLOCK):
        t = run.t_s[start]
        if gap_s and gap_s[0] <= t < gap_s[1]:
            continue
        samples = np.array(run.acceleration[start:start + REPLAY_BLOCK])
        if flat and flat[1] <= t < flat[2]:
            samples[:, flat[0]] = 0.0
        items.append(VibrationBlock(START_NS + int(round(t * 1e9)), REPLAY_FS, run.sensors,
                                    samples))
    items.sort(key=lambda r: r.stamp_ns)
    return items


def write_bag(path, items, storage='mcap'):
    """Write records or CAN frames to a new bag directory; return its path."""
    with BagRecorder(path, storage) as bag:
        for item in items:
            bag.write(item)
    return str(path)


# The validation tests (test_validation_*, test_ross_crosscheck): closed forms and peer codes.
STEEL = {'E': 211e9, 'G': 81.2e9, 'density': 7810.0}
STIFF = 1e13            # N/m: a support this stiff is a pin for these beams (error < 1e-5)
TOLERANCE_PCT = 0.5
MESHES = (4, 8, 16, 32)
FINE_MESH = MESHES[-1]


@dataclass
class Comparison:
    """
    One validated number: ours against the closed form or the peer code.

    Frequencies in Hz (or speeds in rpm, as ``unit`` says); ``mesh`` says
    how the model was discretised.
    """

    case: str
    reference: str
    expected: float
    measured: float
    mesh: str
    unit: str = 'Hz'

    @property
    def error_pct(self):
        """Signed relative error of ``measured`` (%)."""
        return 100.0 * (self.measured / self.expected - 1.0)


def shaft_rig(length, outer_diameter, elements, inner_diameter=0.0, beam='euler-bernoulli',
              bearings=(), disks=(), material=None):
    """
    Rig config dict of one uniform shaft named ``shaft`` (SI numbers).

    ``bearings`` and ``disks`` are lists of config dicts; ``material`` a
    material dict (default steel, E = 211 GPa, G = 81.2 GPa, 7810 kg/m^3).
    """
    return {
        'rig': 'validation',
        'materials': {'m': dict(material or STEEL)},
        'shafts': [{'name': 'shaft', 'material': 'm', 'beam': beam, 'start': 0.0,
                    'sections': [{'length': length, 'outer_diameter': outer_diameter,
                                  'inner_diameter': inner_diameter, 'elements': elements}]}],
        'disks': list(disks),
        'bearings': list(bearings),
    }


def elastic_modes(config, family, speed=0.0, count=None):
    """
    Non-rigid modes of ``family`` of a config dict at ``speed`` (rad/s).

    Sorted by frequency; ``count`` is passed to ``rotor_model.modal.modes``
    (``None`` = dense solve of every mode).
    """
    found = modes(build_model(load_config(config)), speed=speed, count=count)
    return sorted((m for m in found if not m.is_rigid and m.family == family),
                  key=lambda m: m.frequency_hz)


def relative_errors(measured, expected):
    """|measured/expected - 1| elementwise (dimensionless), shapes (n,)."""
    measured = np.asarray(measured, dtype=float)
    expected = np.asarray(expected, dtype=float)
    assert measured.shape == expected.shape, f'{measured.shape} modes found, {expected.shape} ' \
                                             f'expected: {measured}'
    return np.abs(measured / expected - 1.0)


def assert_converges(errors, meshes, min_order):
    """
    Errors (n_meshes, n_modes) fall with every refinement, at ``min_order`` or better.

    Every mode's error must fall from each mesh to the next but the finest
    (where some are near the solver's 1e-6 round-off with stiff pins); the
    worst mode's error must fall at every step, and at the last-but-one step
    by at least 2**min_order (the element's convergence rate).
    """
    errors = np.asarray(errors)
    assert np.all(np.diff(errors[:-1], axis=0) < 0), \
        f'error does not fall with refinement {meshes}:\n{errors}'
    worst = errors.max(axis=1)
    assert np.all(np.diff(worst) < 0), f'worst error does not fall over {meshes}: {worst}'
    order = math.log(worst[-3] / worst[-2]) / math.log(meshes[-2] / meshes[-3])
    assert order > min_order, f'convergence order {order:.2f} below {min_order}: {worst}'


def section(outer, inner=0.0):
    """Area (m^2), second moment (m^4) of a circular tube."""
    return (math.pi / 4 * (outer ** 2 - inner ** 2), math.pi / 64 * (outer ** 4 - inner ** 4))


def drift_comparator():
    """Return a comparator with short delays for drift tests."""
    cfg = ComparatorConfig(
        spectrum=SpectrumConfig(nperseg=2048, overlap=0.5, averages=4, band_hz=(10.0, 1000.0)),
        drift=ModelDriftConfig(tolerance_pct=5.0, on_delay_s=2.0, off_delay_s=1.0))
    return Comparator(cfg)


def bad_data_run(comp):
    """
    Feed a run with NaN, clipped and flat blocks and a 1.2 s silence (STALE) to ``comp``.

    Yields the ComparatorOutput list of each step (speed, block, clock tick).
    """
    comp.on_prediction(sample_prediction(48.0))
    for k, (speed, block) in enumerate(resonance_blocks(90.0, 6.0, 1200.0)):
        if k == 5:
            block.samples = block.samples.copy()
            block.samples[10, 0] = np.nan
        if k == 8:
            block.samples = np.clip(block.samples * 1e4, -490.3, 490.3)
        if k == 11:
            block.samples = np.zeros_like(block.samples)
        if 14 <= k < 20:
            yield [comp.tick(speed.stamp_ns)]
            continue
        yield [comp.on_speed(speed), comp.on_vibration(block), comp.tick(speed.stamp_ns)]


def find_peaks_reference(freqs, spectrum, count, prominence_db, band):
    """
    Return (freqs, values) of pick_peaks as written on scipy.signal.find_peaks, the reference.

    The in-band mask, the prominence ranking and the parabolic refinement of
    the definition ``rotor_monitor.analysis.dsp.pick_peaks`` keeps.
    """
    lo, hi = band
    first = max(int(freqs.searchsorted(lo, side='left')) - 1, 0)
    last = min(int(freqs.searchsorted(hi, side='right')) + 1, spectrum.size)
    level = 10.0 * np.log10(np.maximum(spectrum[first:last], np.finfo(float).tiny))
    idx, props = signal.find_peaks(level, prominence=prominence_db)
    inside = (freqs[first:last][idx] >= lo) & (freqs[first:last][idx] <= hi)
    idx = idx[inside][np.argsort(props['prominences'][inside])[::-1][:count]]
    left, mid, right = level[idx - 1], level[idx], level[idx + 1]
    denom = left - 2 * mid + right
    shift = np.where(denom < 0, 0.5 * (left - right) / np.where(denom < 0, denom, -1.0), 0.0)
    return freqs[first:last][idx] + shift * (freqs[1] - freqs[0]), spectrum[first:last][idx]
