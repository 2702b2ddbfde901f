"""
What a replay lets through to both of its sides: plausible times and speeds.

Input cannot commit unbounded work: the :class:`InputGate` in front of the
alarm and the order-tracking side rejects, and counts per topic, records
stamped far from the recording time (a
:class:`~rotor_monitor.ingest.stamp_window.StampWindow`) and reference
speeds far above the prediction's speed grid.
"""
from collections.abc import Callable
import math
from typing import Optional

from rotor_model.units import RPM_PER_RAD_S
from rotor_monitor.ingest.stamp_window import JUMPS, KINDS, StampWindow, StampWindowConfig
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.ros import messages

RECORDING_TIME = 'recording time'
# A callback taking SpeedSamples (n,) with their recording times (n,) ns: on_speeds(times, samples)
SpeedRun = Callable[[list[int], list[SpeedSample]], None]


def reference_rpm(sample: SpeedSample, reference_shaft: str) -> float:
    """Return the reference shaft's speed (rpm) in a SpeedSample, NaN when it has none."""
    names = sample.names
    if not names or (reference_shaft and reference_shaft not in names):
        return math.nan
    index = names.index(reference_shaft) if reference_shaft else 0
    return float(sample.velocity_rad_s[index]) * RPM_PER_RAD_S


class InputGate:
    """
    The recording time of each item, each record's stamp and each reference speed, checked.

    The recording time of each item (the source's clock) must follow the
    previous ones within the comparator's stamp window, and each record's
    stamp must lie within that window of its recording time; a reference
    speed above ``max_rpm`` is implausible. Both processes of a replay build
    the same gate over the same bag, so they drop the same records.
    """

    def __init__(self, stamps: StampWindowConfig, reference_shaft: str, max_rpm: float):
        """Check stamps in the window ``stamps``, ``reference_shaft`` speeds up to ``max_rpm``."""
        self.recording = StampWindow(stamps)
        self.stamps = StampWindow(stamps)
        self.reference_shaft = reference_shaft
        self.max_rpm = float(max_rpm)
        # What made the current recording time implausible ('' = nothing): its records go too.
        self._time_kind = ''

    def on_time(self, time_ns: int) -> bool:
        """Check the recording time of the next item; True if the clock may move to it."""
        self._time_kind = self.recording.check(RECORDING_TIME, time_ns)
        if not self._time_kind:
            self.stamps.tick(time_ns)
        return not self._time_kind

    def _reject(self, topic: str, kind: str) -> bool:
        # The window's own kinds too: it counts into the same dict of the topic.
        counts = self.stamps.counts.setdefault(topic, dict.fromkeys(KINDS, 0))
        counts[kind] = counts.get(kind, 0) + 1
        return False

    def speed(self, sample: SpeedSample) -> bool:
        """Return True if a SpeedSample may be used (else count why not)."""
        if self._time_kind:
            return self._reject(messages.TOPIC_SPEED, self._time_kind)
        if abs(reference_rpm(sample, self.reference_shaft)) > self.max_rpm:
            return self._reject(messages.TOPIC_SPEED, 'implausible_speed')
        return not self.stamps.check(messages.TOPIC_SPEED, sample.stamp_ns)

    def vibration(self, block: VibrationBlock) -> bool:
        """Return True if a VibrationBlock may be used (else count why not)."""
        if self._time_kind:
            return self._reject(messages.TOPIC_VIBRATION, self._time_kind)
        return not self.stamps.check(messages.TOPIC_VIBRATION, block.stamp_ns)

    def totals(self) -> dict[str, dict[str, int]]:
        """Return {topic: {kind: n}} of every rejection with a count (for the counters)."""
        out = {topic: {k: n for k, n in kinds.items() if n}
               for topic, kinds in self.stamps.counts.items()}
        # A far-off recording time is counted under the topic of its record; only the jumps
        # the recording clock followed are its own.
        jumps = self.recording.counts.get(RECORDING_TIME, {}).get(JUMPS, 0)
        if jumps:
            out[RECORDING_TIME] = {JUMPS: jumps}
        return {topic: kinds for topic, kinds in out.items() if kinds}

    def run_passes(self, times_ns: list[int], samples: list[SpeedSample]) -> bool:
        """
        Whether each of a run of SpeedSamples would pass, after its recording time (none fails).

        ``times_ns`` (n,) their recording times. True: the run is taken as
        :meth:`on_time` and :meth:`speed` for each would take it; False:
        nothing done, give each to on_time and speed.
        """
        reference_shaft, max_rpm = self.reference_shaft, self.max_rpm
        stamps = [sample.stamp_ns for sample in samples]
        if any(abs(reference_rpm(sample, reference_shaft)) > max_rpm for sample in samples) or \
                self.recording.accepted(times_ns) < len(times_ns) or \
                self.stamps.accepted(stamps, times_ns) < len(stamps):
            return False
        self.recording.take(times_ns)
        self.stamps.take(stamps, times_ns)
        self._time_kind = ''
        return True

    def callbacks(self, on_speed: Optional[Callable[[SpeedSample], None]],
                  on_vibration: Optional[Callable[[VibrationBlock], None]],
                  on_time: Optional[Callable[[int], None]] = None,
                  on_speeds: Optional[SpeedRun] = None) -> tuple[
                      Callable[[SpeedSample], None], Callable[[VibrationBlock], None],
                      Callable[[int], None], SpeedRun]:
        """
        Return the pump's speed, vibration, time and speed-run callbacks behind this gate.

        None drops what it would be given. ``on_speeds(times_ns, samples)``
        takes SpeedSamples with their recording times as ``on_time`` and
        ``on_speed`` for each would (default: those, one by one); the run
        callback hands it the runs that pass whole.
        """
        def speed(sample: SpeedSample) -> None:
            if self.speed(sample) and on_speed is not None:
                on_speed(sample)

        def vibration(block: VibrationBlock) -> None:
            if self.vibration(block) and on_vibration is not None:
                on_vibration(block)

        def clock(time_ns: int) -> None:
            if self.on_time(time_ns) and on_time is not None:
                on_time(time_ns)

        def speeds(times_ns: list[int], samples: list[SpeedSample]) -> None:
            if on_speeds is not None and self.run_passes(times_ns, samples):
                on_speeds(times_ns, samples)
                return
            for time_ns, sample in zip(times_ns, samples):
                clock(time_ns)
                speed(sample)
        return speed, vibration, clock, speeds
