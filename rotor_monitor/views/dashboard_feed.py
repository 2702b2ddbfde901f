"""
What a :class:`~rotor_monitor.views.rerun_view.RerunView` is fed, importable without Rerun.

A view in another process (the replay's .rrd writer,
:mod:`rotor_monitor.offline.dashboard_process`) is fed through a pipe: what
crosses it is decided here, with no ``import rerun`` on the sending side.

* :class:`DecimatedSignal` a time signal already decimated for the
  dashboard, the part of a VibrationBlock the view logs (a twentieth of its
  samples at 10 kHz), by the one rule :func:`signal_decimation`;
* :func:`shown` the part of a ComparatorOutput the view logs.
"""
from dataclasses import dataclass

import numpy as np
from rotor_monitor.analysis.comparator import ComparatorOutput

# Target rate (Hz) of the time signals a dashboard logs (RerunView's ``decimate_hz``).
DECIMATE_HZ = 500.0


@dataclass(frozen=True)
class DecimatedSignal:
    """
    A dashboard's time signal: ``samples`` (n, n_channels) m/s^2 of ``channels``.

    Sample k is at ``stamp_ns + k * period_ns`` (ns).
    """

    stamp_ns: int
    period_ns: int
    channels: tuple[str, ...]
    samples: np.ndarray


def signal_decimation(sample_rate_hz: float, decimate_hz: float) -> tuple[int, int]:
    """
    Return (step, period ns): every step-th sample of a signal at ``sample_rate_hz`` (Hz).

    ``step`` the largest that keeps at least ``decimate_hz`` (Hz; 1 below
    it); the period is truncated to whole ns.
    """
    step = max(1, int(sample_rate_hz // decimate_hz))
    return step, int(step * 1e9 / sample_rate_hz)


def shown(out: ComparatorOutput) -> ComparatorOutput:
    """
    Return what a RerunView logs of ``out``: its events and the last frame of each kind.

    RerunView._log_output reads the last spectrum, levels, order track and
    peaks only; the rest need not be pickled to a view in another process.
    """
    return ComparatorOutput(events=out.events, spectra=out.spectra[-1:],
                            overall=out.overall[-1:], orders=out.orders[-1:],
                            peaks=out.peaks[-1:], channels=out.channels, rejected=out.rejected)
