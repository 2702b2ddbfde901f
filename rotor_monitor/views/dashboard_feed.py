"""
What a :class:`~rotor_monitor.views.rerun_view.RerunView` is fed, importable without Rerun.

A view in another process (the replay's .rrd writer,
:mod:`rotor_monitor.offline.dashboard_process`) is fed through a pipe: what
crosses it is decided here, with no ``import rerun`` on the sending side.

* :class:`DecimatedSignal` a time signal already decimated for the
  dashboard, the part of a VibrationBlock the view logs (a twentieth of its
  samples at 10 kHz), by the one rule :func:`signal_decimation`;
* :func:`shown` the part of a ComparatorOutput the view logs (its last
  spectrum up to ``max_freq_hz``, without the PSD and samples: a tenth of
  the bytes).
"""
from dataclasses import dataclass, replace

import numpy as np
from rotor_monitor.analysis.comparator import ComparatorOutput

# Target rate (Hz) of the time signals a dashboard logs (RerunView's ``decimate_hz``).
DECIMATE_HZ = 500.0
# Top (Hz) of the spectra a dashboard logs (RerunView's ``max_freq_hz``).
MAX_FREQ_HZ = 1000.0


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


def shown(out: ComparatorOutput, max_freq_hz: float) -> ComparatorOutput:
    """
    Return what a RerunView logs of ``out``: its events and the last frame of each kind.

    RerunView._log_output reads the last spectrum (its amplitudes up to
    ``max_freq_hz``, Hz), levels, order track and peaks only; the rest (the
    PSD and samples of the spectrum too, left empty) need not be pickled to
    a view in another process.
    """
    spectra = []
    for frame in out.spectra[-1:]:
        keep = frame.freqs_hz <= max_freq_hz
        spectra.append(replace(frame, freqs_hz=frame.freqs_hz[keep],
                               amplitude=frame.amplitude[keep], psd=frame.psd[:0],
                               segment=frame.segment[:0]))
    return ComparatorOutput(events=out.events, spectra=spectra, overall=out.overall[-1:],
                            orders=out.orders[-1:], peaks=out.peaks[-1:],
                            channels=out.channels, rejected=out.rejected)
