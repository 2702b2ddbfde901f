"""
CPU per vibration block on the replay's alarm side (issue 15: target <= 1.2 ms per block).

Reads a bench bag (``bench/replay_speed.py --keep DIR`` writes them: 4
channels at 10 kHz in 4096-sample blocks, a 600 -> 6000 rpm run-up) into
memory, feeds it ``--repeat`` times through a fresh AlarmReplay (no .rrd)
in recording order and prints the CPU time (process_time) per block of
AlarmReplay.on_vibration (coverage, SensorHealthMonitor, the Comparator's
spectra, levels, peaks and drift, the cascade), each block's best over the
repeats (a busy machine slows some passes, not the same blocks in every
one), and what of it the Comparator core, its StreamingSpectrum and the
scipy FFT of the block's segments take.

As a baseline in the same run: the windowed FFTs alone of the same
segments (channel_spectra, the part no cheaper bookkeeping can remove),
and the ratio of the block's cost to it, which depends less on the
machine's load than the milliseconds do.

Run: ``.venv/bin/python bench/vibration_path.py [BAG] [--repeat 5]``
(default bag ``/tmp/b15/runup_2min``).
"""
import argparse
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
from rotor_model.config import load_config  # noqa: E402
from rotor_monitor.analysis import comparator  # noqa: E402
from rotor_monitor.analysis.dsp import channel_spectra, StreamingSpectrum  # noqa: E402
from rotor_monitor.ingest.sources import BagSource  # noqa: E402
from rotor_monitor.offline.alarm_replay import AlarmReplay  # noqa: E402
from rotor_monitor.offline.replay import prediction_for  # noqa: E402
from rotor_monitor.offline.settings import ReplaySettings  # noqa: E402
from rotor_monitor.records import SpeedSample, VibrationBlock  # noqa: E402

CONFIG = os.path.join(ROOT, 'config', 'example_rig.yaml')
TARGET_MS = 1.2


def _timed(owner, name, spent):
    """Wrap ``owner.name`` to add its CPU seconds of the current block to ``spent[name]``."""
    real = getattr(owner, name)

    def call(*args, **kwargs):
        start = time.process_time()
        try:
            return real(*args, **kwargs)
        finally:
            spent[name] = spent.get(name, 0.0) + time.process_time() - start
    setattr(owner, name, call)


def per_block(items, prediction, settings, repeat):
    """Return {part: (n_blocks,) best CPU s over ``repeat`` passes} of the vibration path."""
    spent = {}
    _timed(comparator.Comparator, 'on_vibration', spent)
    _timed(StreamingSpectrum, 'feed', spent)
    best = {}
    for _ in range(repeat):
        replay = AlarmReplay(prediction, settings)
        rows = {}
        for item in items:
            replay.on_time(item.stamp_ns)
            if isinstance(item, SpeedSample):
                replay.on_speed(item)
                continue
            spent.clear()
            start = time.process_time()
            replay.on_vibration(item)
            rows.setdefault('block', []).append(time.process_time() - start)
            for name in ('on_vibration', 'feed'):
                rows.setdefault(name, []).append(spent.get(name, 0.0))
        for name, values in rows.items():
            best[name] = np.minimum(best[name], values) if name in best else np.array(values)
    return best


def fft_baseline(blocks, settings, repeat):
    """Return (n_blocks,) best CPU s of the windowed FFTs of each block's segments alone."""
    config = settings.comparator.spectrum
    best = None
    for _ in range(repeat):
        stream = None
        times = []
        for block in blocks:
            if stream is None:
                stream = StreamingSpectrum(config, block.sample_rate_hz, len(block.channels))
            frames = stream.feed(block.samples, block.stamp_ns)
            segments = np.stack([frame.segment.T for frame in frames]) if frames else None
            start = time.process_time()
            if segments is not None:
                channel_spectra(segments, block.sample_rate_hz, config.window)
            times.append(time.process_time() - start)
        best = np.array(times) if best is None else np.minimum(best, times)
    return best


def main():
    """Read the bag, time the vibration path and the bare FFTs, print ms per block and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', nargs='?', default='/tmp/b15/runup_2min')
    parser.add_argument('--repeat', type=int, default=5, help='passes; each block its best')
    args = parser.parse_args()
    settings = ReplaySettings(progress=False)
    prediction = prediction_for(load_config(CONFIG), settings.n_modes)
    items = list(BagSource(args.bag, rate=0.0))
    blocks = [item for item in items if isinstance(item, VibrationBlock)]
    best = per_block(items, prediction, settings, args.repeat)
    fft = fft_baseline(blocks, settings, args.repeat)
    block_ms = 1e3 * best['block'].mean()
    print(f'{len(blocks)} blocks of {blocks[0].samples.shape[0]} samples x '
          f'{len(blocks[0].channels)} channels at {blocks[0].sample_rate_hz:g} Hz, '
          f'best of {args.repeat} passes per block')
    print(f'AlarmReplay.on_vibration {block_ms:6.3f} ms CPU per block '
          f'(target <= {TARGET_MS} ms: {block_ms / TARGET_MS:.2f} of it)')
    print(f'  Comparator.on_vibration {1e3 * best["on_vibration"].mean():6.3f} ms, of which '
          f'StreamingSpectrum.feed {1e3 * best["feed"].mean():6.3f} ms')
    print(f'  baseline, the windowed FFTs of the same segments alone: '
          f'{1e3 * fft.mean():6.3f} ms per block; the block costs '
          f'{best["block"].mean() / fft.mean():.1f} times that')
    print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
