"""
Multi-channel sample blocks and speed samples from decoded CAN frames.

The sensors of one DBC accelerometer message are one ADC: sampled together,
frames with the same sequence number cover the same instants. Their samples
go into shared blocks (VibrationBlock (block_size, n_channels), one stamp),
block k holding sample indices [k*N, (k+1)*N); a block is published when
every channel has filled it, or LAG_FRAMES frames after its end with NaN
where one channel's frames are missing. Rows no channel has (a hole in the
whole stream) split the block, so the stamps show the gap.

Time stamps come from the ADC's sample clock, not from frame arrival: the
first frame anchors the clock (the frame is sent after its last sample, and
its sequence number says how many frames came before), and sample i is
``i / fs`` after sample 0. Frames can only be late (bus arbitration, driver
latency), never early, so the clock follows the lower envelope of the
arrival times: a frame earlier than predicted moves the anchor back to it
at once, a later one only by CLOCK_GAIN of the difference (which follows
the drift of the DAQ clock against the host). Arrival jitter therefore does
not move the block stamps. A frame further than the resync tolerance from
its predicted time re-anchors the ADC (counted as ``resyncs``).

A frame's index comes from the clock to within a few frames and is made
exact by its sequence counter, so gaps longer than the counter wrap are
measured right. Gaps (missing frames), duplicates and out-of-order frames
(both dropped) are counted in :class:`IngestCounters`; nothing raises.
"""
from dataclasses import asdict, dataclass

import can
import numpy as np
from rotor_model.errors import ConfigError
from rotor_monitor.ingest.can_codec import (
    FRAME_FAULTS,
    FrameError,
    RigCodec,
    SampleFrame,
    TachReading,
)
from rotor_monitor.records import SpeedSample, VibrationBlock

# Fraction of a late frame's timing residual fed back into the sample clock per frame.
CLOCK_GAIN = 0.001
# A block is published once every channel filled it, or this many frames after its end.
LAG_FRAMES = 8
# SocketCAN error-frame class bit for bus-off (linux/can/error.h CAN_ERR_BUSOFF).
CAN_ERR_BUSOFF = 0x40


@dataclass
class IngestCounters:
    """
    Running counts reported in the ingest diagnostics.

    Frame faults (FRAME_FAULTS) count dropped frames by kind;
    ``missing_frames`` the frames lost in ``sequence_gaps`` gaps (sample
    frames) and ``tach_missing`` those of the tach counters.
    """

    frames: int = 0
    tach_frames: int = 0
    sample_frames: int = 0
    blocks: int = 0
    speed_samples: int = 0
    sequence_gaps: int = 0
    missing_frames: int = 0
    tach_missing: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    resyncs: int = 0
    unknown_id: int = 0
    wrong_dlc: int = 0
    unknown_channel: int = 0
    error_frame: int = 0
    remote_frame: int = 0
    undecodable: int = 0
    bus_off: int = 0
    bus_errors: int = 0
    reconnects: int = 0

    def as_dict(self) -> dict[str, int]:
        """Return the counts as an ordered dict name -> int."""
        return asdict(self)

    @property
    def dropped(self) -> int:
        """Frames received but not used (faults, duplicates, out of order)."""
        return sum(getattr(self, kind) for kind in FRAME_FAULTS) + self.duplicates + \
            self.out_of_order


class _GroupStream:
    """
    Sample clock and pending blocks of one ADC (the sensors of one DBC message).

    Block k holds absolute sample indices [k*N, (k+1)*N) of every channel.
    """

    def __init__(self, sensors: tuple[str, ...], sample_rate_hz: float, block_size: int,
                 frame_id: str, anchor_ns: float) -> None:
        self.sensors = sensors
        self.column = {s: i for i, s in enumerate(sensors)}
        self.sample_rate_hz = sample_rate_hz
        self.block_size = block_size
        self.frame_id = frame_id
        self.anchor_ns = anchor_ns            # time of sample index 0 (float ns)
        self.last_frame: dict[str, int] = {}  # sensor -> absolute frame index of its last frame
        self.last_stamp: dict[str, int] = {}  # sensor -> stamp of its last frame
        # block index -> [samples (N, n) float32, samples written per channel, complete channels]
        self.pending: dict[int, list] = {}
        self.newest = 0                # one past the newest sample index written

    def sample_time_ns(self, index: int) -> float:
        """Return the stamp (ns) of absolute sample ``index`` on this ADC's clock."""
        return self.anchor_ns + index * 1e9 / self.sample_rate_hz

    def reset(self, anchor_ns: float) -> None:
        """Restart the clock at ``anchor_ns``, forget the counters; pending blocks must be out."""
        self.anchor_ns = anchor_ns
        self.last_frame.clear()
        self.last_stamp.clear()
        self.newest = 0

    def write(self, sensor: str, start: int, samples: np.ndarray) -> None:
        """Put ``samples`` of ``sensor`` at absolute sample index ``start``."""
        n = self.block_size
        column = self.column[sensor]
        end = start + samples.size
        for k in range(start // n, (end - 1) // n + 1):
            block = self.pending.get(k)
            if block is None:
                block = self.pending[k] = [
                    np.full((n, len(self.sensors)), np.nan, np.float32),
                    [0] * len(self.sensors), 0]
            lo, hi = max(start, k * n), min(end, (k + 1) * n)
            block[0][lo - k * n:hi - k * n, column] = samples[lo - start:hi - start]
            block[1][column] += hi - lo
            if block[1][column] >= n and hi - lo > 0 and block[1][column] - (hi - lo) < n:
                block[2] += 1
        self.newest = max(self.newest, end)

    def ready(self, lag: int) -> list[VibrationBlock]:
        """Pop the complete blocks and those ``lag`` samples overdue, in time order."""
        out = []
        while self.pending:
            k = min(self.pending)
            block = self.pending[k]
            if block[2] < len(self.sensors) and (k + 1) * self.block_size + lag > self.newest:
                break
            del self.pending[k]
            out.extend(self._blocks(k, block[0]))
        return out

    def flush(self) -> list[VibrationBlock]:
        """Pop every pending block (end of a replay or a re-anchor)."""
        out = [b for k in sorted(self.pending) for b in self._blocks(k, self.pending[k][0])]
        self.pending.clear()
        return out

    def _blocks(self, k: int, samples: np.ndarray) -> list[VibrationBlock]:
        # Rows no channel has (a hole in the whole stream) split the block, so the
        # stamps show the gap; one channel's missing samples stay NaN.
        present = ~np.all(np.isnan(samples), axis=1)
        edges = np.flatnonzero(np.diff(np.concatenate([[False], present, [False]]).astype(int)))
        return [VibrationBlock(
            stamp_ns=int(round(self.sample_time_ns(k * self.block_size + first))),
            sample_rate_hz=self.sample_rate_hz, channels=self.sensors,
            samples=samples[first:last].copy(), frame_id=self.frame_id)
            for first, last in zip(edges[::2], edges[1::2])]


class BlockAssembler:
    """
    Turn decoded frames into VibrationBlock and SpeedSample records.

    ``codec`` a RigCodec; ``block_size`` samples per published block;
    ``resync_tolerance_s`` how far (s) a frame may be from its predicted time
    before the channel is re-anchored; ``speed_timeout_s`` after which a
    shaft's last reading is too old to join a speed sample. The first mapped
    shaft is the reference: each of its readings emits one SpeedSample with
    every shaft read within the timeout, in map order.
    """

    def __init__(self, codec: RigCodec, block_size: int = 1024, frame_id: str = 'rig',
                 resync_tolerance_s: float = 0.05, speed_timeout_s: float = 0.5) -> None:
        if block_size < 1:
            raise ConfigError(f'block_size {block_size}: must be >= 1 sample')
        self.codec = codec
        self.block_size = int(block_size)
        self.frame_id = frame_id
        self.resync_tolerance_ns = resync_tolerance_s * 1e9
        self.speed_timeout_ns = speed_timeout_s * 1e9
        self.counters = IngestCounters()
        self.last_fault = ''
        self._groups: dict[str, _GroupStream] = {}
        self._tach: dict[str, TachReading] = {}
        self._reference = codec.shafts[0] if codec.shafts else None

    def feed(self, msg: can.Message) -> list[VibrationBlock | SpeedSample]:
        """
        Consume one python-can Message; return the records it completes.

        Bad frames are counted (kind in FRAME_FAULTS, duplicates,
        out_of_order) and give an empty list.
        """
        counters = self.counters
        counters.frames += 1
        try:
            readings = self.codec.decode(msg)
        except FrameError as err:
            setattr(counters, err.kind, getattr(counters, err.kind) + 1)
            if err.kind == 'error_frame' and msg.arbitration_id & CAN_ERR_BUSOFF:
                counters.bus_off += 1
            self.last_fault = str(err)
            return []
        out: list[VibrationBlock | SpeedSample] = []
        for reading in readings:
            if isinstance(reading, SampleFrame):
                out.extend(self._samples(reading))
            elif isinstance(reading, TachReading):
                out.extend(self._speed(reading))
        return out

    def flush(self) -> list[VibrationBlock]:
        """Publish every partial block (end of a replay); return them."""
        blocks = [b for group in self._groups.values() for b in group.flush()]
        self.counters.blocks += len(blocks)
        return blocks

    def note_bus_error(self, bus_off: bool = False) -> None:
        """Count a bus error reported by the interface (and whether it was bus-off)."""
        self.counters.bus_errors += 1
        self.counters.bus_off += int(bool(bus_off))

    def _group(self, frame: SampleFrame) -> _GroupStream:
        group = self._groups.get(frame.group)
        if group is None:
            sensors = self.codec.sensor_groups.get(frame.group, (frame.sensor,))
            group = self._groups[frame.group] = _GroupStream(
                sensors, frame.sample_rate_hz, self.block_size, self.frame_id,
                self._anchor(frame, frame.samples.size))
        return group

    def _samples(self, frame: SampleFrame) -> list[VibrationBlock]:
        counters = self.counters
        counters.sample_frames += 1
        group = self._group(frame)
        n = frame.samples.size
        out: list[VibrationBlock] = []
        index = self._frame_index(group, frame, n)
        if index is None:
            return out
        residual = frame.stamp_ns - group.sample_time_ns((index + 1) * n - 1)
        if abs(residual) > self.resync_tolerance_ns:
            counters.resyncs += 1
            self.last_fault = f'{frame.sensor}: frame {residual / 1e6:+.1f} ms from the ' \
                'sample clock, re-anchored (check sample_rate)'
            out.extend(self._flushed(group))
            group.reset(self._anchor(frame, n))
            index = max(frame.sequence, 0)
        else:
            group.anchor_ns += residual if residual < 0.0 else CLOCK_GAIN * residual
        last = group.last_frame.get(frame.sensor)
        if last is not None and index - last > 1:
            counters.sequence_gaps += 1
            counters.missing_frames += index - last - 1
            self.last_fault = f'{frame.sensor}: {index - last - 1} frame(s) missing before ' \
                f'sequence {frame.sequence}'
        group.last_frame[frame.sensor] = index
        group.last_stamp[frame.sensor] = frame.stamp_ns
        group.write(frame.sensor, index * n, frame.samples)
        blocks = group.ready(LAG_FRAMES * n)
        counters.blocks += len(blocks)
        out.extend(blocks)
        return out

    @staticmethod
    def _anchor(frame: SampleFrame, n: int) -> float:
        """Time (ns) of sample 0 if ``frame`` is frame number ``sequence`` of its ADC."""
        last_sample = (max(frame.sequence, 0) + 1) * n - 1
        return frame.stamp_ns - last_sample * 1e9 / frame.sample_rate_hz

    def _flushed(self, group: _GroupStream) -> list[VibrationBlock]:
        blocks = group.flush()
        self.counters.blocks += len(blocks)
        return blocks

    def _frame_index(self, group: _GroupStream, frame: SampleFrame, n: int) -> int | None:
        """
        Absolute frame index of ``frame`` on its ADC's clock, or None for a frame to drop.

        The clock gives the index to within a few frames; the sequence
        counter (when there is one) makes it exact: the index with that
        counter value nearest to the clock's estimate.
        """
        period_ns = n * 1e9 / frame.sample_rate_hz
        estimate = (frame.stamp_ns - group.anchor_ns) / period_ns - 1.0 + 1.0 / n
        if frame.sequence < 0:
            index = int(round(estimate))
        else:
            modulus = frame.modulus
            index = int(frame.sequence + modulus * round((estimate - frame.sequence) / modulus))
        last = group.last_frame.get(frame.sensor)
        if last is not None and index <= last:
            if index == last:
                self.counters.duplicates += 1
                self.last_fault = f'{frame.sensor}: duplicate sequence {frame.sequence}'
            else:
                self.counters.out_of_order += 1
                self.last_fault = f'{frame.sensor}: sequence {frame.sequence} after a later ' \
                    'frame (out of order)'
            return None
        return index

    def _speed(self, reading: TachReading) -> list[SpeedSample]:
        counters = self.counters
        counters.tach_frames += 1
        last = self._tach.get(reading.shaft)
        if last is not None:
            if reading.stamp_ns < last.stamp_ns:
                counters.out_of_order += 1
                self.last_fault = f'{reading.shaft}: tach frame time went backwards'
                return []
            if reading.counter >= 0 and last.counter >= 0:
                step = (reading.counter - last.counter) % reading.modulus
                if step == 0:
                    counters.duplicates += 1
                    self.last_fault = f'{reading.shaft}: duplicate tach counter {reading.counter}'
                    return []
                counters.tach_missing += step - 1
        self._tach[reading.shaft] = reading
        if reading.shaft != self._reference:
            return []
        fresh = [self._tach[s] for s in self.codec.shafts if s in self._tach
                 and reading.stamp_ns - self._tach[s].stamp_ns <= self.speed_timeout_ns]
        angles = np.array([r.angle_rad for r in fresh])
        counters.speed_samples += 1
        return [SpeedSample(
            stamp_ns=reading.stamp_ns, names=tuple(r.shaft for r in fresh),
            velocity_rad_s=np.array([r.speed_rad_s for r in fresh]),
            position_rad=None if np.all(np.isnan(angles)) else angles)]
