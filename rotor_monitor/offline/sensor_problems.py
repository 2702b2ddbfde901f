"""
When each vibration channel had a problem: NaN/inf, clipped or flat-lined blocks.

Both sides of a replay keep one :class:`SensorProblems` over their own
SensorHealthMonitor (the comparator's config, the same blocks): the alarm
side reports the intervals, the order side drops the order-point columns
they touch.
"""
import numpy as np
from rotor_model.units import NS
from rotor_monitor.alarms import SensorHealthMonitor
from rotor_monitor.analysis.order_tracking import OrderPoint
from rotor_monitor.offline.series import Intervals
from rotor_monitor.records import VibrationBlock

HEALTH_KEYS = ('nonfinite_blocks', 'clipped_blocks', 'flat_blocks')


class SensorProblems:
    """
    Per-channel problem intervals from a SensorHealthMonitor's counters.

    ``by_channel`` channel -> {kind: Intervals} of the blocks with NaN/inf,
    clipped or flat-lined samples (HEALTH_KEYS); :meth:`update` after the
    monitor checked a block; :meth:`valid` which channels of an order point
    had no problem during its revolutions.
    """

    def __init__(self, health: SensorHealthMonitor, revolutions: float):
        """Watch ``health``; order points span ``revolutions`` shaft revolutions."""
        self.health = health
        self.revolutions = revolutions
        self.by_channel: dict[str, dict[str, Intervals]] = {}
        self._seen: dict[str, list[int]] = {}

    def update(self, block: VibrationBlock, end_ns: int) -> None:
        """Turn counter increases since the last block into intervals [stamp, end_ns]."""
        for name in block.channels:
            counters = self.health.counters(name)
            counts = [counters[k] for k in HEALTH_KEYS]
            before = self._seen.get(name, [0] * len(HEALTH_KEYS))
            if counts == before:  # the usual block: no new problem
                continue
            for kind, now, was in zip(HEALTH_KEYS, counts, before):
                if now > was:
                    problems = self.by_channel.setdefault(name, {})
                    problems.setdefault(kind, Intervals(join_ns=NS // 10)).add(
                        block.stamp_ns, end_ns)
            self._seen[name] = counts

    def valid(self, point: OrderPoint, channels: tuple[str, ...]) -> np.ndarray:
        """Return (n_channels,) bool: ``channels`` of an OrderPoint free of problems."""
        half_ns = int(0.5 * self.revolutions * 60.0 / max(point.speed_rpm, 1e-9) * NS)
        return np.array([not any(iv.overlaps(point.stamp_ns - half_ns, point.stamp_ns + half_ns)
                                 for iv in self.by_channel.get(name, {}).values())
                         for name in channels])
