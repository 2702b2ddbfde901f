"""
The bands and stays of the critical-speed monitor, and what lets it skip most steps.

:class:`~rotor_monitor.alarms.critical_speed.CriticalSpeedMonitor` watches
one :class:`CriticalBand` per critical speed and keeps a :class:`Stay` for
each band the speed is inside. At 100 Hz most speed samples change no
band's state: :func:`band_edges` are the speeds where one can change, and
:class:`QuietLimits` what can end a run of such quiet steps (a dwell trip,
the end of an off delay), :func:`quiet_pending` takes such steps.
"""
import bisect
from collections.abc import Collection, Sequence
from dataclasses import dataclass
import math

from rotor_model.results import CriticalSpeed
from rotor_model.units import NS

# Relative distance from an edge (see band_edges) inside which a step is not taken as quiet, and
# the largest margin (%) edges are kept for (1 - k/100 keeps its digits).
EDGE_SLACK = 1e-9
MAX_EDGE_PCT = 90.0


@dataclass
class Stay:
    """
    One stay inside a critical speed's margin (ns of message time, rpm).

    ``entry_side`` +1 entered from above the critical speed, -1 from below,
    0 unknown (the first speed after a stale gap); ``steady_ns`` the
    quasi-steady time inside so far; ``outside_since_ns`` when the speed
    left margin + hysteresis (None while back inside); ``tripped`` dwell ERROR.
    """

    entry_ns: int
    entry_rpm: float
    entry_side: int
    outside_since_ns: int | None = None
    steady_ns: int = 0
    tripped: bool = False


@dataclass(frozen=True)
class QuietLimits:
    """
    What can end a run of quiet steps (``CriticalSpeedMonitor._quiet_step``), in ns.

    Of the stays inside margin + hysteresis not yet tripped: the most
    quasi-steady time and the first entry (None without such a stay); of the
    stays outside it: the earliest time it left (None without one).
    """

    most_steady_ns: int | None
    first_entry_ns: int
    first_outside_ns: int | None

    @classmethod
    def of(cls, stays: Collection[Stay]) -> 'QuietLimits':
        """Return the limits of ``stays``."""
        inside = [stay for stay in stays if stay.outside_since_ns is None and not stay.tripped]
        outside = [stay.outside_since_ns for stay in stays if stay.outside_since_ns is not None]
        return cls(max((stay.steady_ns for stay in inside), default=None),
                   min((stay.entry_ns for stay in inside), default=0),
                   min(outside, default=None))


@dataclass(frozen=True)
class CriticalBand:
    """One watched critical speed and its margin (%)."""

    critical: CriticalSpeed
    margin_pct: float

    def label(self) -> str:
        """Return the operator name of this critical speed."""
        c = self.critical
        return (f'{c.rpm:.0f} rpm (mode {c.mode_index} {c.family} {c.whirl}, '
                f'order {c.order:g}, {c.frequency_hz:.1f} Hz)')


def band_edges(bands: list[CriticalBand], hysteresis_pct: float) -> list[float] | None:
    """
    Return the sorted speeds (rpm) at which a band's state can change; None if not describable.

    For each band its critical speed (a pass) and where its separation
    (:func:`~rotor_monitor.alarms.critical_speed.separation_pct`) reaches
    the margin (entry) and margin + hysteresis (exit): for a percentage k
    in [0, MAX_EDGE_PCT] the speeds N_c / (1 + k/100) and
    N_c / (1 - k/100). Between two speeds with no
    edge within EDGE_SLACK of either (rounding of the edges and of the
    percentages, far below it), every band is on the same side of each.
    """
    edges = []
    for band in bands:
        critical = band.critical.rpm
        if not 0.0 < critical < math.inf:
            return None
        edges.append(critical)
        for pct in (band.margin_pct, band.margin_pct + hysteresis_pct):
            if not 0.0 <= pct <= MAX_EDGE_PCT:
                return None
            edges += [critical / (1.0 + pct / 100.0), critical / (1.0 - pct / 100.0)]
    return sorted(edges)


@dataclass(frozen=True)
class QuietBounds:
    """
    The settings a quiet step is tested against (the CriticalSpeedConfig's, in ns).

    ``dwell_ns``, ``max_inside_ns``, ``off_delay_ns`` dwell_time_s,
    max_inside_time_s, off_delay_s; ``max_acceleration_rpm_s`` faster speed
    changes are implausible.
    """

    dwell_ns: float
    max_inside_ns: float
    off_delay_ns: float
    max_acceleration_rpm_s: float


def quiet_pending(edges: list[float], bounds: QuietBounds, limits: QuietLimits, last_ns: int,
                  last_rpm: float, pending_ns: int, stamps_ns: Sequence[int],
                  rpm: Sequence[float], steady: Sequence[bool]) -> tuple[int, int]:
    """
    Return (how many of the first steps are quiet, the quasi-steady time (ns) pending after them).

    From the last speed (``last_ns``, ``last_rpm``) with ``pending_ns``
    pending, through ``stamps_ns`` (n,) increasing, ``rpm`` (n,) and
    whether each step was quasi-steady, ``steady`` (n,). A step is quiet
    when it is plausible, no edge of ``edges`` (:func:`band_edges`) lies between its two speeds
    (no band is entered, left or passed, every stay keeps its side of
    margin + hysteresis) and no stay of ``limits`` is due to trip or to end
    its off delay: it changes no band's state, and each stay inside gains
    the step as quasi-steady time, pending for all of them.
    """
    left, right = bisect.bisect_left, bisect.bisect_right
    most_steady_ns, first_entry_ns = limits.most_steady_ns, limits.first_entry_ns
    first_outside_ns = limits.first_outside_ns
    max_acceleration = bounds.max_acceleration_rpm_s
    for i, (stamp_ns, value, is_steady) in enumerate(zip(stamps_ns, rpm, steady)):
        if stamp_ns <= last_ns or \
                abs(value - last_rpm) / ((stamp_ns - last_ns) / NS) > max_acceleration:
            return i, pending_ns
        low, high = (last_rpm, value) if last_rpm <= value else (value, last_rpm)
        if not (low > 0.0 and high < math.inf) or \
                left(edges, low * (1.0 - EDGE_SLACK)) != right(edges, high * (1.0 + EDGE_SLACK)):
            return i, pending_ns
        pending = pending_ns + stamp_ns - last_ns if is_steady else pending_ns
        if most_steady_ns is not None and (most_steady_ns + pending >= bounds.dwell_ns or
                                           stamp_ns - first_entry_ns >= bounds.max_inside_ns):
            return i, pending_ns
        if first_outside_ns is not None and not stamp_ns - first_outside_ns < bounds.off_delay_ns:
            return i, pending_ns
        last_ns, last_rpm, pending_ns = stamp_ns, value, pending
    return len(stamps_ns), pending_ns
