"""
CPU per speed sample on the replay's alarm side (issue 15: target <= 10 us real per sample).

Reads the speed samples of a bench bag (``bench/replay_speed.py --keep DIR``
writes them; 100 Hz, a 600 -> 6000 rpm run-up through the example rig's 33
critical speeds) into memory, then prints the CPU time (process_time,
best of ``--repeat``) per sample of

* the main-process chain of a replay: IngestPump -> InputGate ->
  AlarmReplay.on_speeds (runs of samples between clock ticks) ->
  Comparator.on_speed_run, and as a baseline in the same run the samples
  one by one (AlarmReplay.on_speed / on_time -> Comparator.on_speed);
* Comparator.on_speed alone;
* CriticalSpeedMonitor.update with its quiet steps, and as a baseline in the
  same run with every sample taking the full step (every band near the
  speed stepped), with their ratio.

Run: ``.venv/bin/python bench/speed_path.py [BAG] [--repeat 5]`` (default
bag ``/tmp/b15/runup_2min``). The numbers need an idle machine; the ratio
less so.
"""
import argparse
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from rotor_model.config import load_config  # noqa: E402
from rotor_model.units import RPM_PER_RAD_S  # noqa: E402
from rotor_monitor.alarms import CriticalSpeedMonitor  # noqa: E402
from rotor_monitor.analysis.comparator import Comparator  # noqa: E402
from rotor_monitor.ingest.source_base import MemorySource  # noqa: E402
from rotor_monitor.ingest.sources import BagSource  # noqa: E402
from rotor_monitor.offline.alarm_replay import AlarmReplay  # noqa: E402
from rotor_monitor.offline.gate import InputGate  # noqa: E402
from rotor_monitor.offline.reading import recording_pump, rig_codec  # noqa: E402
from rotor_monitor.offline.replay import prediction_for  # noqa: E402
from rotor_monitor.offline.settings import ReplaySettings  # noqa: E402
from rotor_monitor.records import SpeedSample  # noqa: E402

CONFIG = os.path.join(ROOT, 'config', 'example_rig.yaml')


def best_cpu_s(run, repeat):
    """Return the least CPU time (s) of ``repeat`` calls of ``run``."""
    best = float('inf')
    for _ in range(repeat):
        start = time.process_time()
        run()
        best = min(best, time.process_time() - start)
    return best


def main():
    """Read the speed samples, time the three paths, print us per sample."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', nargs='?', default='/tmp/b15/runup_2min')
    parser.add_argument('--repeat', type=int, default=5)
    args = parser.parse_args()
    source = BagSource(args.bag, rate=0.0)
    items = [(source.time_ns, item) for item in source if isinstance(item, SpeedSample)]
    samples = [item for _, item in items]
    rpms = [float(s.velocity_rad_s[0]) * RPM_PER_RAD_S for s in samples]
    settings = ReplaySettings(progress=False)
    rig = load_config(CONFIG)
    codec, _ = rig_codec(settings, rig)
    prediction = prediction_for(rig, settings.n_modes)

    def chain(runs=True):
        alarms = AlarmReplay(prediction, settings)
        gate = InputGate(settings.comparator.stamps, settings.comparator.reference_shaft,
                         alarms.max_rpm)
        pump = recording_pump(lambda: MemorySource(items, 'speed samples in memory'), codec,
                              gate, alarms.on_speed,
                              alarms.on_vibration, alarms.on_time,
                              alarms.on_speeds if runs else None)
        while pump.step(timeout=0.0):
            pass

    def comparator():
        comp = Comparator()
        comp.on_prediction(prediction)
        for sample in samples:
            comp.on_speed(sample)

    def critical(quiet):
        monitor = CriticalSpeedMonitor()
        monitor.set_critical_speeds(prediction.critical_speeds)
        if not quiet:
            monitor._edges = None  # every sample takes the full step
        for sample, rpm in zip(samples, rpms):
            monitor.update(sample.stamp_ns, rpm)

    n = len(samples)
    us = {label: best_cpu_s(run, args.repeat) / n * 1e6 for label, run in (
        ('chain', chain), ('one by one', lambda: chain(False)), ('comparator', comparator),
        ('quiet', lambda: critical(True)), ('full', lambda: critical(False)))}
    print(f'{n} speed samples of {args.bag}, {len(prediction.critical_speeds)} critical speeds; '
          f'CPU per sample, best of {args.repeat}:')
    print(f'  replay alarm side (pump, gate, AlarmReplay, Comparator) {us["chain"]:6.2f} us '
          f'(target <= 9 us); samples one by one {us["one by one"]:6.2f} us (same run): '
          f'{us["one by one"] / us["chain"]:.1f}x')
    print(f'  Comparator.on_speed                                      {us["comparator"]:6.2f} us')
    print(f'  CriticalSpeedMonitor.update, quiet steps {us["quiet"]:6.2f} us; every step full '
          f'{us["full"]:6.2f} us (same run): {us["full"] / us["quiet"]:.1f}x')
    print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
