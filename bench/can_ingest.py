"""
CAN ingest throughput and latency (issue 7 target: >= 20 000 frames/s with no loss).

Eight accelerometer channels in classic-CAN ACCEL frames (3 samples per
frame, the worst case: most frames per sample) plus a 100 Hz tach:

1. core: decode (cantools) + block assembly of pre-built frames, one core;
2. baseline: a bare python-can virtual-bus send/recv loop in this process;
3. node, replay: ingest_node replaying a candump log as fast as possible,
   blocks received by a subscriber counted against the frames (loss);
4. node, live: frames sent on a virtual bus at 8000 frames/s (a saturated
   1 Mbit/s classic CAN bus; the sender shares this process and its GIL, so
   it is not the throughput test), frame-to-block latency measured from the
   ingest receiving the frame that completes a block to the subscriber
   getting that block, p50/p99.

Ratios are printed against the baseline and the target measured in this run.
DDS stays on this host (shared memory, random domain).
"""
import os
import random
import tempfile
import threading
import time

os.environ.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'SHM')
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SYSTEM_DEFAULT')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))

import can  # noqa: E402 - the DDS environment must be set before ROS is loaded
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rotor_monitor.ingest.block_assembler import BlockAssembler  # noqa: E402
from rotor_monitor.ingest.can_codec import ChannelMap, RigCodec  # noqa: E402
from rotor_monitor.ros.ingest_node import config_path, IngestNode  # noqa: E402
from rotor_monitor.ros.messages import (  # noqa: E402
    decode_vibration,
    topic_class,
    TOPIC_VIBRATION,
    VIBRATION_QOS,
)

TARGET_FRAMES_S = 20000.0
CHANNELS = 8
SPF = 3
BLOCK = 1020
LIVE_RATE = 8000.0
SENSORS = [f'ch{i}=ACCEL:{i}' for i in range(CHANNELS)]


def make_frames(codec, n_frames, frame_rate, start):
    """Return ``n_frames`` ACCEL frames (+ tach) stamped as sent at ``frame_rate`` from start."""
    rng = np.random.default_rng(0)
    samples = rng.normal(0, 5, (n_frames, SPF)).astype(np.float32)
    frames = []
    for k in range(n_frames):
        t = start + k / frame_rate
        frames.append(codec.sample_message(f'ch{k % CHANNELS}', t, k // CHANNELS, samples[k]))
        if k % int(frame_rate / 100) == 0:
            frames.append(codec.tach_message('engine', t, 300.0, 0.0, k))
    return frames


def codec_for(frame_rate):
    """Codec whose sample rate makes ``frame_rate`` frames/s over the channels."""
    sample_rate = frame_rate * SPF / CHANNELS
    return RigCodec.from_file(config_path('rig.dbc'),
                              ChannelMap.parse(['engine=TACH_1'], SENSORS, sample_rate)), \
        sample_rate


def bench_core(frames, codec):
    """Frames/s through decode + assembly on this core."""
    assembler = BlockAssembler(codec, BLOCK)
    start = time.perf_counter()
    for msg in frames:
        assembler.feed(msg)
    elapsed = time.perf_counter() - start
    assert assembler.counters.dropped == 0 and assembler.counters.sequence_gaps == 0
    return len(frames) / elapsed


def bench_baseline(frames):
    """Frames/s of a bare virtual-bus send (thread) + recv loop, no decoding."""
    rx = can.Bus(interface='virtual', channel='bench_baseline')
    tx = can.Bus(interface='virtual', channel='bench_baseline')
    sender = threading.Thread(target=lambda: [tx.send(m) for m in frames])
    start = time.perf_counter()
    sender.start()
    got = 0
    while got < len(frames):
        if rx.recv(1.0) is None:
            break
        got += 1
    elapsed = time.perf_counter() - start
    sender.join()
    rx.shutdown()
    tx.shutdown()
    return got / elapsed


class BlockCounter:
    """Subscriber bookkeeping: blocks, samples, frame-to-block latency (s)."""

    def __init__(self):
        self.blocks = 0
        self.samples = 0
        self.latency = []
        self.completed_at = {}
        self.last_wall = time.monotonic()

    def instrument(self, assembler):
        """Note when the frame that completes each block was handed to ``assembler``."""
        feed = assembler.feed

        def timed_feed(msg):
            received = time.monotonic()
            records = feed(msg)
            for record in records:
                self.completed_at[getattr(record, 'stamp_ns', None)] = received
            return records
        assembler.feed = timed_feed

    def __call__(self, msg):
        """Count one vibration message."""
        now = time.monotonic()
        block = decode_vibration(msg)
        self.blocks += 1
        self.samples += block.samples.size
        received = self.completed_at.pop(block.stamp_ns, None)
        if received is not None:
            self.latency.append(now - received)
        self.last_wall = now


def run_node(params, feed=None, expected_samples=0, timeout_s=120.0):
    """Run ingest_node + a subscriber until every sample arrived; return (counter, node, s)."""
    rclpy.init()
    node = IngestNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    sub = rclpy.create_node('bench_subscriber')
    counter = BlockCounter()
    counter.instrument(node.pump.assembler)
    sub.create_subscription(topic_class(TOPIC_VIBRATION), TOPIC_VIBRATION, counter,
                            VIBRATION_QOS)
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    executor.add_node(sub)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    time.sleep(1.0)
    start = time.perf_counter()
    if feed is not None:
        feed()
    end = time.monotonic() + timeout_s
    while counter.samples < expected_samples and time.monotonic() < end and \
            time.monotonic() - counter.last_wall < 10.0:
        time.sleep(0.01)
    elapsed = time.perf_counter() - start
    executor.shutdown()
    node.destroy_node()
    sub.destroy_node()
    rclpy.try_shutdown()
    return counter, node, elapsed


def main():
    """Run the four measurements and print rates, ratios and latency."""
    codec, sample_rate = codec_for(LIVE_RATE)
    frames = make_frames(codec, 120000, LIVE_RATE, 1000.0)
    sample_frames = sum(1 for m in frames if m.arbitration_id == 0x200)
    core = bench_core(frames, codec)
    baseline = bench_baseline(frames[:60000])
    print(f'frames: {len(frames)} ({sample_frames} ACCEL x {SPF} samples, '
          f'{CHANNELS} channels, tach 100 Hz)')
    print(f'baseline virtual bus send+recv : {baseline:10.0f} frames/s')
    print(f'core decode + assembly         : {core:10.0f} frames/s  '
          f'({core / baseline:.2f} x baseline, {core / TARGET_FRAMES_S:.2f} x target)')

    common = {'speed_channels': ['engine=TACH_1'], 'vibration_channels': SENSORS,
              'sample_rate': sample_rate, 'block_size': BLOCK}
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, 'bench.log')
        with can.Logger(log) as logger:
            for msg in frames:
                logger.on_message_received(msg)
        expected = sample_frames * SPF
        counter, node, elapsed = run_node(dict(common, source='log', path=log,
                                               replay_rate=0.0), None, expected)
        rate = node.pump.counters.frames / elapsed
        lost = expected - counter.samples
        print(f'node, log replay as fast as possible: {rate:10.0f} frames/s  '
              f'({rate / baseline:.2f} x baseline, {rate / TARGET_FRAMES_S:.2f} x target), '
              f'{counter.blocks} blocks, {lost} samples lost')

    live = make_frames(codec, int(LIVE_RATE * 4), LIVE_RATE, 0.0)
    live_samples = sum(1 for m in live if m.arbitration_id == 0x200) * SPF

    lateness = []

    def feed():
        bus = can.Bus(interface='virtual', channel='bench_live', preserve_timestamps=True)
        wall0 = time.time() + 0.05
        for msg in live:
            msg.timestamp += wall0
            delay = msg.timestamp - time.time()
            if delay > 0.0005:
                time.sleep(delay)
            lateness.append(-delay)
            bus.send(msg)
        bus.shutdown()

    # Small blocks (80 ms) give enough latency samples in a 4 s run.
    counter, node, elapsed = run_node(dict(common, channel='bench_live', block_size=240), feed,
                                      live_samples - 240 * CHANNELS)
    latency = np.array(counter.latency) * 1e3
    counters = node.pump.counters
    print(f'node, live virtual bus at {LIVE_RATE:.0f} frames/s: {counters.frames} of '
          f'{len(live)} frames received (sender at most {max(lateness) * 1e3:.1f} ms behind '
          f'schedule), {counters.dropped} dropped, {counters.sequence_gaps} gaps, '
          f'{counter.blocks} blocks; frame-to-block latency over {latency.size} blocks: '
          f'p50 {np.percentile(latency, 50):.2f} ms, p99 {np.percentile(latency, 99):.2f} ms')


if __name__ == '__main__':
    main()
