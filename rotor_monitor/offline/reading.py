"""
How a replay reads its recording: the rig's CAN codec and an ingest pump over the file.

Each side of a replay (and the probe before them) reads the recording
through its own :class:`~rotor_monitor.ingest.pump.IngestPump` over a
:class:`RecordingOpener`, which keeps the source it opened for the
counters once the pump has closed it.
"""
from collections.abc import Callable
from pathlib import Path
from typing import Optional

from rotor_model.config import RigConfig
from rotor_monitor.ingest import sources
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.can_codec import ChannelMap, RigCodec
from rotor_monitor.ingest.pump import IngestPump
from rotor_monitor.offline.gate import InputGate
from rotor_monitor.offline.settings import ReplaySettings
from rotor_monitor.records import SpeedSample, VibrationBlock
from rotor_monitor.shipped import config_path
from rotor_monitor.sim.simulator import channel_map_for


def rig_codec(settings: ReplaySettings, rig: RigConfig) -> tuple[RigCodec, Path]:
    """Return (RigCodec for raw CAN frames in the recording, path of its DBC)."""
    dbc = Path(settings.dbc or config_path('rig.dbc'))
    if settings.speed_channels or settings.vibration_channels:
        channel_map = ChannelMap.parse(settings.speed_channels, settings.vibration_channels,
                                       settings.sample_rate_hz)
    else:
        channel_map = channel_map_for(rig, sample_rate_hz=settings.sample_rate_hz)
    return RigCodec.from_file(str(dbc), channel_map), dbc


class RecordingOpener:
    """
    Open a recording as a replay source, as fast as it reads; keep the last one opened.

    ``source`` the Source opened last (None before), still there after the
    pump closed it, for its faults and report.
    """

    def __init__(self, path: str | Path, settings: ReplaySettings):
        """Open ``path`` (bag or CAN log) with the topics of ``settings``."""
        self.path = str(path)
        self.speed_topic = settings.speed_topic
        self.vibration_topic = settings.vibration_topic
        self.source: Optional[sources.Source] = None

    def __call__(self) -> sources.Source:
        """Return a new Source over the recording."""
        self.source = sources.open_source('auto', self.path, rate=0.0,
                                          speed_topic=self.speed_topic,
                                          vibration_topic=self.vibration_topic)
        return self.source


def recording_pump(opener: RecordingOpener, codec: RigCodec, gate: InputGate,
                   on_speed: Optional[Callable[[SpeedSample], None]],
                   on_vibration: Optional[Callable[[VibrationBlock], None]],
                   on_time: Optional[Callable[[int], None]] = None,
                   on_speeds: Optional[Callable[[list[int], list[SpeedSample]], None]] = None
                   ) -> IngestPump:
    """
    Return an IngestPump over ``opener`` whose records and times pass through ``gate``.

    ``on_speeds(times_ns, samples)`` (optional) takes runs of consecutive
    SpeedSamples with their recording times as ``on_time`` and ``on_speed``
    for each would.
    """
    speed, vibration, clock, speeds = gate.callbacks(on_speed, on_vibration, on_time, on_speeds)
    return IngestPump(opener, BlockAssembler(codec), speed, vibration, on_time=clock,
                      on_speeds=speeds if on_speeds is not None else None)
