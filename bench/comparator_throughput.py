"""
Comparator throughput, node real-time margin, alarm latency and memory.

Run: ``.venv/bin/python bench/comparator_throughput.py [--minutes 10]``.
Prints, with ratios against the issue-6 targets and a baseline measured in
the same run (the bare FFTs of the same segments):

* samples/s per core through the Comparator core (8 channels, 25.6 kHz,
  CPU time of this process) - target >= 2 M samples/s per core;
* samples/s through comparator_node over DDS shared memory, blocks dropped -
  target: keep up with 8 x 25.6 kHz (204.8 k samples/s), none dropped;
* alarm latency from a speed message to the alarms message, p50/p99 -
  target p99 < 20 ms;
* resident memory over ``--minutes`` of rig time through the core - flat.
"""
import argparse
import os
import random
import threading
import time

os.environ.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'SHM')
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SYSTEM_DEFAULT')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ.setdefault('TELEMETRY_ENABLED', 'false')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402 - DDS env before rclpy loads
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rotor_model.results import CampbellResult, CriticalSpeed, TrackedMode  # noqa: E402
from rotor_monitor.analysis.comparator import Comparator  # noqa: E402
from rotor_monitor.analysis.dsp import segment_spectra, SpectrumConfig  # noqa: E402
from rotor_monitor.records import Prediction, SpeedSample, VibrationBlock  # noqa: E402
from rotor_monitor.ros import messages  # noqa: E402
from rotor_monitor.ros.comparator_node import ComparatorNode  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from tqdm import tqdm  # noqa: E402

FS = 25600.0
CHANNELS = tuple(f'acc{i}' for i in range(8))
BLOCK = 2560
RAD_S_PER_RPM = 2 * np.pi / 60
CORE_TARGET = 2e6
REALTIME = FS * len(CHANNELS)
LATENCY_TARGET_MS = 20.0


def prediction():
    """Return a one-mode prediction with its 1x critical speed at 3000 rpm (+-10 %)."""
    mode = TrackedMode(0, 'lateral', 'forward', np.full(2, 50.0), np.full(2, 0.03))
    cs = [CriticalSpeed(3000.0, 1.0, 0, 50.0, 'lateral', 'forward', 0.03, 16.7, 10.0, 20.0)]
    return Prediction(cs, CampbellResult(np.array([0.0, 6000.0]), [mode], [1.0, 2.0, 0.5],
                                         cs, (1000.0, 2500.0)), 'bench')


def signal_blocks(n_blocks, rpm=1800.0, seed=0):
    """Return a list of (speed sample, vibration block): 1x, 2x and noise on 8 channels."""
    rng = np.random.default_rng(seed)
    omega = rpm * RAD_S_PER_RPM
    out = []
    for k in range(n_blocks):
        t = (k * BLOCK + np.arange(BLOCK)) / FS
        x = (0.5 * np.cos(omega * t)[:, None] + 0.2 * np.cos(2 * omega * t)[:, None]
             + 0.05 * rng.standard_normal((BLOCK, len(CHANNELS)))).astype(np.float32)
        stamp = int(round(k * BLOCK / FS * 1e9))
        out.append((SpeedSample(stamp, ('engine',), np.array([omega]),
                                np.array([omega * t[0]])), VibrationBlock(stamp, FS, CHANNELS, x)))
    return out


def rss_mib():
    """Return this process's resident set size in MiB (Linux /proc)."""
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 2 ** 20


def bench_core(blocks):
    """Return (samples/s per core through the Comparator, baseline FFT samples/s per core)."""
    comp = Comparator()
    comp.on_prediction(prediction())
    t0 = time.process_time()
    for speed, block in blocks:
        comp.on_speed(speed)
        comp.on_vibration(block)
    core = len(blocks) * BLOCK * len(CHANNELS) / (time.process_time() - t0)
    cfg = SpectrumConfig()
    data = np.concatenate([b.samples for _, b in blocks]).astype(np.float64)
    segments = np.lib.stride_tricks.sliding_window_view(data, cfg.nperseg, axis=0)[::cfg.hop]
    t0 = time.process_time()
    for seg in segments:
        segment_spectra(seg.T[None], FS, cfg.window)
    baseline = data.size / (time.process_time() - t0)
    return core, baseline


def bench_memory(minutes):
    """Return RSS (MiB) after each rig minute pushed through the Comparator."""
    comp = Comparator()
    comp.on_prediction(prediction())
    per_minute = int(60 * FS / BLOCK)
    template = signal_blocks(50)
    samples = []
    for minute in tqdm(range(minutes), desc='memory (rig minutes)', unit='min'):
        for k in range(per_minute):
            speed, block = template[k % len(template)]
            stamp = int(round((minute * per_minute + k) * BLOCK / FS * 1e9))
            comp.on_speed(SpeedSample(stamp, speed.names, speed.velocity_rad_s,
                                      speed.position_rad))
            comp.on_vibration(VibrationBlock(stamp, FS, CHANNELS, block.samples))
        samples.append(rss_mib())
    return samples, comp


class NodeBench:
    """comparator_node and a feeder node, each spun by its own executor thread."""

    def __init__(self):
        """Start the node under test (fast alarms: no delays, no hysteresis)."""
        self.node = ComparatorNode(parameter_overrides=[
            Parameter('critical_off_delay_s', value=0.0),
            Parameter('critical_hysteresis_pct', value=0.0),
            Parameter('max_acceleration_rpm_s', value=1e7),
            Parameter('stale_timeout_s', value=30.0)])
        self.feeder = rclpy.create_node('bench_feeder')
        self.pub_speed = self.feeder.create_publisher(
            JointState, messages.TOPIC_SPEED, messages.SPEED_QOS)
        self.pub_vib = self.feeder.create_publisher(
            messages.topic_class(messages.TOPIC_VIBRATION), messages.TOPIC_VIBRATION,
            messages.VIBRATION_QOS)
        self.alarm_times = []
        self._end_ns = 0
        self.feeder.create_subscription(DiagnosticArray, messages.TOPIC_ALARMS,
                                        self._on_alarms, messages.ALARM_QOS)
        pubs = [self.feeder.create_publisher(messages.topic_class(topic), topic,
                                             messages.PREDICTION_QOS)
                for topic in (messages.TOPIC_CRITICAL_SPEEDS, messages.TOPIC_CAMPBELL)]
        for pub, msg in zip(pubs, messages.encode_prediction_typed(prediction())):
            pub.publish(msg)
        self.executors = []
        for node in (self.node, self.feeder):
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            threading.Thread(target=executor.spin, daemon=True).start()
            self.executors.append(executor)
        end = time.monotonic() + 10
        while self.node.comparator.prediction is None and time.monotonic() < end:
            time.sleep(0.01)

    def _on_alarms(self, msg):
        """Record the arrival time and critical-speed level of every alarms message."""
        level = messages.decode_alarms(msg)[1][0].level
        self.alarm_times.append((time.perf_counter(), level))

    def _base_ns(self, blocks):
        """Return a stamp origin after every stamp sent so far; reserve the blocks' span."""
        base = max(self.feeder.get_clock().now().nanoseconds, self._end_ns)
        self._end_ns = base + blocks[-1][1].stamp_ns + int(BLOCK / FS * 1e9)
        return base

    def _publish(self, base_ns, speed, block):
        """Publish one speed sample and one vibration block, stamped from ``base_ns``."""
        stamp = base_ns + block.stamp_ns
        self.pub_speed.publish(messages.encode_speed(SpeedSample(
            stamp, speed.names, speed.velocity_rad_s, speed.position_rad)))
        self.pub_vib.publish(messages.encode_vibration_typed(VibrationBlock(
            stamp, FS, CHANNELS, block.samples)))

    def _wait(self, target, timeout_s=30.0):
        """Wait until the node has processed ``target`` blocks (or the timeout)."""
        end = time.monotonic() + timeout_s
        while self.node.comparator.blocks_processed < target and time.monotonic() < end:
            time.sleep(0.0005)

    def throughput(self, blocks, window=20):
        """Publish with at most ``window`` blocks in flight; return (samples/s, blocks lost)."""
        start = self.node.comparator.blocks_processed
        base_ns = self._base_ns(blocks)
        t0 = time.perf_counter()
        for k, (speed, block) in enumerate(blocks):
            self._wait(start + k - window, timeout_s=5.0)
            self._publish(base_ns, speed, block)
        self._wait(start + len(blocks))
        elapsed = time.perf_counter() - t0
        done = self.node.comparator.blocks_processed - start
        return done * BLOCK * len(CHANNELS) / elapsed, len(blocks) - done

    def realtime(self, blocks):
        """Publish at the rig's real rate; return (blocks lost, CPU share of this process)."""
        start = self.node.comparator.blocks_processed
        base_ns = self._base_ns(blocks)
        period = BLOCK / FS
        t0, c0 = time.perf_counter(), time.process_time()
        for k, (speed, block) in enumerate(blocks):
            delay = t0 + k * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            self._publish(base_ns, speed, block)
        self._wait(start + len(blocks), timeout_s=5.0)
        cpu = (time.process_time() - c0) / (time.perf_counter() - t0)
        return len(blocks) - (self.node.comparator.blocks_processed - start), cpu

    def latency(self, toggles):
        """Step the speed in and out of the 3000 rpm margin; return latencies in ms."""
        latencies = []
        # Stamps advance with the wall clock, after every block stamp already sent.
        offset_ns = max(0, self._end_ns - self.feeder.get_clock().now().nanoseconds)
        for i in range(toggles):
            rpm = 3000.0 if i % 2 == 0 else 2000.0
            expected = 1 if i % 2 == 0 else 0
            seen = len(self.alarm_times)
            t0 = time.perf_counter()
            stamp = self.feeder.get_clock().now().nanoseconds + offset_ns
            self.pub_speed.publish(messages.encode_speed(SpeedSample(
                stamp, ('engine',), np.array([rpm * RAD_S_PER_RPM]))))
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                new = [(t, lv) for t, lv in self.alarm_times[seen:] if lv == expected]
                if new:
                    latencies.append((new[0][0] - t0) * 1e3)
                    break
                time.sleep(0.0002)
            time.sleep(0.01)
        return np.array(latencies)

    def close(self):
        """Stop the executors and destroy the nodes."""
        for executor in self.executors:
            executor.shutdown()
        self.node.destroy_node()
        self.feeder.destroy_node()


def main():
    """Run every measurement and print the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=int, default=10, help='rig minutes for the memory run')
    parser.add_argument('--node-blocks', type=int, default=200, help='blocks through the node')
    parser.add_argument('--realtime-blocks', type=int, default=100,
                        help='blocks published at the real rate (10 per second)')
    parser.add_argument('--toggles', type=int, default=200, help='speed steps for the latency')
    args = parser.parse_args()
    blocks = signal_blocks(200)
    core, baseline = bench_core(blocks)
    print(f'core: {core / 1e6:.2f} M samples/s per core (target {CORE_TARGET / 1e6:.0f} M: '
          f'ratio {core / CORE_TARGET:.2f}); bare FFT baseline {baseline / 1e6:.2f} M samples/s '
          f'(core/baseline {core / baseline:.2f}); real-time 8 x 25.6 kHz needs '
          f'{REALTIME / core * 100:.1f} % of a core')
    rclpy.init()
    bench = NodeBench()
    try:
        rate, lost = bench.throughput(signal_blocks(args.node_blocks, seed=1))
        print(f'node: {rate / 1e3:.0f} k samples/s through comparator_node over DDS SHM, '
              f'feeder in the same process (real-time {REALTIME / 1e3:.1f} k: ratio '
              f'{rate / REALTIME:.2f}); blocks lost {lost}')
        lost, cpu = bench.realtime(signal_blocks(args.realtime_blocks, seed=2))
        print(f'node at real time (8 x 25.6 kHz, {BLOCK}-sample blocks): blocks lost {lost}, '
              f'process CPU {cpu * 100:.0f} % of one core (node + feeder + DDS)')
        lat = bench.latency(args.toggles)
        if lat.size:
            p50, p99 = np.percentile(lat, [50, 99])
            print(f'alarm latency speed -> alarms: p50 {p50:.2f} ms, p99 {p99:.2f} ms over '
                  f'{lat.size}/{args.toggles} steps (target p99 < {LATENCY_TARGET_MS:.0f} ms: '
                  f'ratio {p99 / LATENCY_TARGET_MS:.2f})')
        else:
            print('alarm latency: no alarm messages received')
    finally:
        bench.close()
        rclpy.try_shutdown()
    start = rss_mib()
    rss, comp = bench_memory(args.minutes)
    print(f'memory: RSS {start:.1f} MiB before, after each rig minute '
          f'{", ".join(f"{v:.1f}" for v in rss)} MiB; growth after minute 1: '
          f'{rss[-1] - rss[0]:+.1f} MiB; alarm log {len(comp.log)} events (bounded)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
