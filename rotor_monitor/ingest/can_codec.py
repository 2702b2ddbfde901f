"""
DBC encoding and decoding of the rig's tach and accelerometer frames (cantools).

The DBC (``config/rig.dbc`` or the rig's own) says where the bits are; a
:class:`ChannelMap` says which message and signal belongs to which shaft or
sensor, so a rig keeps its own DBC and only writes the mapping:

* speed entries ``SHAFT=MESSAGE[.SIGNAL]`` (e.g. ``engine=TACH_1`` or
  ``engine=EEC1.EngSpeed``); the speed signal unit (rpm, rad/s, Hz) comes
  from the DBC; the angle, angle-valid and counter signals are used when the
  message has them;
* vibration entries ``SENSOR=MESSAGE[:CHANNEL_ID]`` (e.g. ``de_y=ACCEL_FD:0``);
  without ``:CHANNEL_ID`` the message carries one sensor only. The sample
  signals are those whose name starts with the sample prefix, taken in
  natural name order as consecutive samples in time (the frame is sent after
  its last sample); their unit (m/s^2, g, mg) comes from the DBC.

Decoded values are SI: rad/s, rad, m/s^2; time stamps integer ns.
"""
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import math
import os
import re
from typing import Any, cast, Optional, Union

import can
import cantools
from cantools.database.can import Database, Message
from cantools.database.can.signal import Signal
import numpy as np
from rotor_model.errors import RotorModelError

# Factor from a DBC unit string to SI, per quantity.
SPEED_UNITS = {'rpm': 2.0 * math.pi / 60.0, '1/min': 2.0 * math.pi / 60.0,
               'rad/s': 1.0, 'hz': 2.0 * math.pi, 'rps': 2.0 * math.pi}
ANGLE_UNITS = {'deg': math.pi / 180.0, '°': math.pi / 180.0, 'rad': 1.0}
ACCELERATION_UNITS = {'m/s^2': 1.0, 'm/s2': 1.0, 'm/s²': 1.0, 'm/s/s': 1.0,
                      'g': 9.80665, 'mg': 9.80665e-3}

# Kinds of bad frames counted by the block assembler.
FRAME_FAULTS = ('unknown_id', 'wrong_dlc', 'unknown_channel', 'error_frame',
                'remote_frame', 'undecodable')


class FrameError(RotorModelError):
    """
    A received frame that cannot be used; ``kind`` is one of FRAME_FAULTS.

    Live code counts these by kind and goes on.
    """

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class SignalNames:
    """
    Signal names looked up in every mapped message (defaults match rig.dbc).

    A message need not have the optional ones (angle, angle-valid, counter,
    channel, sequence); the speed signal and the samples are required.
    """

    speed: str = 'ShaftSpeed'
    angle: str = 'ShaftAngle'
    angle_valid: str = 'AngleValid'
    counter: str = 'Counter'
    channel: str = 'Channel'
    sequence: str = 'Sequence'
    sample_prefix: str = 'Sample'


@dataclass(frozen=True)
class ChannelMap:
    """
    Which DBC message/signal is which shaft and sensor.

    ``speeds`` tuple of (shaft, message, speed_signal or None);
    ``sensors`` tuple of (sensor, message, channel_id or None);
    ``sample_rate_hz`` accelerometer sample rate in Hz, or 0.0 to take the
    DBC message attribute ``SampleRate``.
    """

    speeds: tuple[tuple[str, str, Optional[str]], ...]
    sensors: tuple[tuple[str, str, Optional[int]], ...]
    sample_rate_hz: float = 0.0
    signals: SignalNames = SignalNames()

    @classmethod
    def parse(cls, speed_entries: Iterable[str], vibration_entries: Iterable[str],
              sample_rate_hz: float = 0.0, signals: SignalNames = SignalNames()) -> 'ChannelMap':
        """
        Build the map from ``SHAFT=MESSAGE[.SIGNAL]`` and ``SENSOR=MESSAGE[:ID]`` strings.

        Raises RotorModelError naming the bad entry and the allowed form.
        """
        speeds: list[tuple[str, str, Optional[str]]] = []
        for entry in speed_entries:
            match = re.fullmatch(r'\s*([\w./-]+)\s*=\s*(\w+)(?:\.(\w+))?\s*', entry)
            if not match:
                raise RotorModelError(
                    f'speed_channels entry {entry!r}: expected SHAFT=MESSAGE[.SIGNAL], '
                    "e.g. 'engine=TACH_1' or 'engine=EEC1.EngSpeed'")
            shaft, message, signal = match.groups()
            speeds.append((shaft, message, signal))
        sensors: list[tuple[str, str, Optional[int]]] = []
        for entry in vibration_entries:
            match = re.fullmatch(r'\s*([\w./-]+)\s*=\s*(\w+)(?::(\d+))?\s*', entry)
            if not match:
                raise RotorModelError(
                    f'vibration_channels entry {entry!r}: expected SENSOR=MESSAGE[:CHANNEL_ID], '
                    "e.g. 'de_y=ACCEL_FD:0'")
            sensor, message, channel = match.groups()
            sensors.append((sensor, message, None if channel is None else int(channel)))
        for what, names in (('shaft', [s[0] for s in speeds]),
                            ('sensor', [s[0] for s in sensors])):
            duplicates = sorted({n for n in names if names.count(n) > 1})
            if duplicates:
                raise RotorModelError(f'{what} mapped twice in the channel map: {duplicates}')
        if not sample_rate_hz >= 0.0:
            raise RotorModelError(
                f'sample_rate {sample_rate_hz!r} Hz: must be > 0, or 0 to use the DBC SampleRate')
        return cls(tuple(speeds), tuple(sensors), float(sample_rate_hz), signals)


@dataclass
class TachReading:
    """
    One decoded speed frame: ``speed_rad_s`` (rad/s), ``angle_rad`` (rad, NaN if none).

    ``counter`` is the rolling counter or -1, wrapping at ``modulus``;
    ``stamp_ns`` the frame time (ns).
    """

    shaft: str
    stamp_ns: int
    speed_rad_s: float
    angle_rad: float
    counter: int
    modulus: int = 256


@dataclass
class SampleFrame:
    """
    One decoded accelerometer frame: consecutive samples of one sensor.

    ``samples`` float32 (n,) in m/s^2, the last sample taken at ``stamp_ns``
    (frame time, ns); ``sequence`` the per-channel counter or -1; ``modulus``
    the counter wrap (256 for 8 bits); ``sample_rate_hz`` in Hz; ``group``
    the DBC message name: the sensors of one message are one ADC, sampled
    together, so frames with the same sequence cover the same instants.
    """

    sensor: str
    stamp_ns: int
    sequence: int
    modulus: int
    sample_rate_hz: float
    samples: np.ndarray
    group: str = ''


def _unit_factor(signal: Signal, table: dict[str, float], quantity: str,
                 message: Message) -> float:
    """SI factor of ``signal``'s DBC unit, or RotorModelError naming the allowed units."""
    unit = (signal.unit or '').strip()
    factor = table.get(unit.lower(), table.get(unit))
    if factor is None:
        raise RotorModelError(
            f'DBC signal {message.name}.{signal.name}: unit {unit!r} is not a {quantity} unit; '
            f'allowed: {sorted(table)}')
    return factor


def _natural_key(name: str) -> list[int | str]:
    """Sort key that orders Sample2 before Sample10."""
    return [int(part) if part.isdigit() else part for part in re.split(r'(\d+)', name)]


class _TachDecoder:
    """Decoder of one message carrying one or more shaft speeds."""

    def __init__(self, message: Message, names: SignalNames) -> None:
        self.message = message
        self.shafts: list[tuple[str, str, float]] = []
        signal_names = {s.name for s in message.signals}
        self.angle = names.angle if names.angle in signal_names else None
        self.angle_valid = names.angle_valid if names.angle_valid in signal_names else None
        self.counter = names.counter if names.counter in signal_names else None
        self.modulus = (1 << message.get_signal_by_name(self.counter).length
                        if self.counter else 0)
        # 1.0 (never used) for a message without an angle signal.
        self.angle_factor = (1.0 if self.angle is None else _unit_factor(
            message.get_signal_by_name(self.angle), ANGLE_UNITS, 'angle', message))

    def add(self, shaft: str, signal_name: str) -> None:
        """Read ``shaft`` from ``signal_name`` of this message."""
        try:
            signal = self.message.get_signal_by_name(signal_name)
        except KeyError:
            raise RotorModelError(
                f'speed channel {shaft!r}: message {self.message.name} has no signal '
                f'{signal_name!r}; it has {[s.name for s in self.message.signals]}') from None
        self.shafts.append((shaft, signal_name,
                            _unit_factor(signal, SPEED_UNITS, 'speed', self.message)))

    def decode(self, values: dict[str, Any], stamp_ns: int) -> list[TachReading]:
        """Return the readings of every mapped shaft from a decoded signal dict."""
        angle = math.nan
        if self.angle is not None and (self.angle_valid is None or values[self.angle_valid]):
            angle = values[self.angle] * self.angle_factor
        counter = int(values[self.counter]) if self.counter is not None else -1
        return [TachReading(shaft, stamp_ns, values[signal] * factor, angle, counter,
                            self.modulus) for shaft, signal, factor in self.shafts]


class _SampleDecoder:
    """Decoder of one accelerometer message (one or several channels)."""

    def __init__(self, message: Message, names: SignalNames, sample_rate_hz: float) -> None:
        self.message = message
        samples = sorted((s for s in message.signals if s.name.startswith(names.sample_prefix)),
                         key=lambda s: _natural_key(s.name))
        if not samples:
            raise RotorModelError(
                f'DBC message {message.name}: no sample signals starting with '
                f'{names.sample_prefix!r}; it has {[s.name for s in message.signals]}')
        self.sample_names = [s.name for s in samples]
        self.factor = _unit_factor(samples[0], ACCELERATION_UNITS, 'acceleration', message)
        signal_names = {s.name for s in message.signals}
        self.channel = names.channel if names.channel in signal_names else None
        self.sequence = names.sequence if names.sequence in signal_names else None
        self.modulus = (1 << message.get_signal_by_name(self.sequence).length
                        if self.sequence else 0)
        rate = sample_rate_hz or float(getattr(
            message.dbc.attributes.get('SampleRate'), 'value', 0.0) if message.dbc else 0.0)
        if not rate > 0.0:
            raise RotorModelError(
                f'DBC message {message.name}: no sample rate; set the sample_rate parameter (Hz) '
                'or a SampleRate message attribute in the DBC')
        self.sample_rate_hz = rate
        self.sensors: dict[Optional[int], str] = {}

    def add(self, sensor: str, channel_id: Optional[int]) -> None:
        """Read ``sensor`` from frames with ``channel_id`` (None: every frame)."""
        if channel_id is not None and self.channel is None:
            raise RotorModelError(
                f'vibration channel {sensor!r}: message {self.message.name} has no channel '
                f'signal, map it as {sensor}={self.message.name} without :{channel_id}')
        if channel_id is None and self.channel is not None:
            raise RotorModelError(
                f'vibration channel {sensor!r}: message {self.message.name} carries several '
                f'channels, map it as {sensor}={self.message.name}:CHANNEL_ID')
        if channel_id in self.sensors:
            raise RotorModelError(
                f'vibration channel {sensor!r}: {self.message.name}:{channel_id} is already '
                f'mapped to {self.sensors[channel_id]!r}')
        self.sensors[channel_id] = sensor

    def decode(self, values: dict[str, Any], stamp_ns: int) -> list[SampleFrame]:
        """Return the SampleFrame of a decoded signal dict (FrameError: unmapped channel)."""
        channel = int(values[self.channel]) if self.channel is not None else None
        sensor = self.sensors.get(channel)
        if sensor is None:
            raise FrameError('unknown_channel',
                             f'{self.message.name}: channel id {channel} is not mapped')
        samples = np.fromiter((values[name] for name in self.sample_names), np.float64,
                              len(self.sample_names))
        sequence = int(values[self.sequence]) if self.sequence is not None else -1
        return [SampleFrame(sensor, stamp_ns, sequence, self.modulus, self.sample_rate_hz,
                            (samples * self.factor).astype(np.float32), self.message.name)]


class RigCodec:
    """
    Frames <-> readings for one DBC and one channel map.

    ``decode(msg)`` turns a python-can Message into a list of TachReading /
    SampleFrame (raising FrameError for a frame to count and drop);
    ``tach_message`` and ``sample_message`` encode for the simulator.
    """

    def __init__(self, database: Database, channel_map: ChannelMap) -> None:
        self.database = database
        self.channel_map = channel_map
        self._decoders: dict[tuple[int, bool], _TachDecoder | _SampleDecoder] = {}
        names = channel_map.signals
        for shaft, message_name, signal in channel_map.speeds:
            message = self._message(message_name, f'speed channel {shaft!r}')
            decoder = self._decoder_for(message, _TachDecoder, names)
            decoder.add(shaft, signal or names.speed)
        for sensor, message_name, channel_id in channel_map.sensors:
            message = self._message(message_name, f'vibration channel {sensor!r}')
            decoder = self._decoder_for(message, _SampleDecoder, names,
                                        channel_map.sample_rate_hz)
            decoder.add(sensor, channel_id)
        self._tach_of = {shaft: d for d in self._decoders.values()
                         if isinstance(d, _TachDecoder) for shaft, _, _ in d.shafts}
        self._sensor_of = {sensor: (d, channel) for d in self._decoders.values()
                           if isinstance(d, _SampleDecoder)
                           for channel, sensor in d.sensors.items()}

    @classmethod
    def from_file(cls, dbc_path: Union[str, 'os.PathLike[str]'],
                  channel_map: ChannelMap) -> 'RigCodec':
        """Load ``dbc_path`` (any format cantools reads) and build the codec."""
        try:
            database = cantools.database.load_file(str(dbc_path), strict=True)
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as err:
            raise RotorModelError(f'DBC file {dbc_path}: cannot load: {err}') from None
        if not isinstance(database, Database):  # e.g. a .cdd diagnostics database
            raise RotorModelError(f'DBC file {dbc_path}: not a CAN database (a '
                                  f'{type(database).__module__} one); give a .dbc, .kcd, '
                                  '.arxml or .sym file')
        return cls(database, channel_map)

    def _message(self, name: str, what: str) -> Message:
        try:
            return self.database.get_message_by_name(name)
        except KeyError:
            raise RotorModelError(
                f'{what}: no message {name!r} in the DBC; it has '
                f'{sorted(m.name for m in self.database.messages)}') from None

    def _decoder_for(self, message, kind, *args):
        key = (message.frame_id, message.is_extended_frame)
        decoder = self._decoders.get(key)
        if decoder is None:
            decoder = self._decoders[key] = kind(message, *args)
        elif not isinstance(decoder, kind):
            raise RotorModelError(
                f'DBC message {message.name} is mapped both as a speed and a vibration message')
        return decoder

    @property
    def shafts(self) -> tuple[str, ...]:
        """Return the mapped shaft names in map order."""
        return tuple(s[0] for s in self.channel_map.speeds)

    @property
    def mapped_ids(self) -> tuple[tuple[str, str], ...]:
        """Return ((DBC message name, frame id as candump writes it), ...) of mapped messages."""
        return tuple((d.message.name, f'0x{frame_id:08X}' if extended else f'0x{frame_id:03X}')
                     for (frame_id, extended), d in sorted(self._decoders.items()))

    @property
    def sensors(self) -> tuple[str, ...]:
        """Return the mapped sensor names in map order."""
        return tuple(s[0] for s in self.channel_map.sensors)

    @property
    def sensor_groups(self) -> dict[str, tuple[str, ...]]:
        """Return {DBC message name: its sensors in map order} (one ADC per message)."""
        groups: dict[str, list[str]] = {}
        for sensor, message, _ in self.channel_map.sensors:
            groups.setdefault(message, []).append(sensor)
        return {message: tuple(sensors) for message, sensors in groups.items()}

    def sample_rate_hz(self, sensor: str) -> float:
        """Return the sample rate (Hz) of ``sensor``."""
        return self._sensor_of[sensor][0].sample_rate_hz

    def samples_per_frame(self, sensor: str) -> int:
        """Return the number of samples one frame of ``sensor`` carries."""
        return len(self._sensor_of[sensor][0].sample_names)

    def decode(self, msg: can.Message) -> list[TachReading] | list[SampleFrame]:
        """
        Return the readings carried by ``msg`` (python-can Message), stamped with its time.

        Raises FrameError (kind in FRAME_FAULTS) for error, remote, unknown,
        wrong-length or unmapped frames.
        """
        if msg.is_error_frame:
            raise FrameError('error_frame', f'error frame at t={msg.timestamp:.6f} s')
        if msg.is_remote_frame:
            raise FrameError('remote_frame', f'remote frame 0x{msg.arbitration_id:X}')
        decoder = self._decoders.get((msg.arbitration_id, msg.is_extended_id))
        if decoder is None:
            raise FrameError('unknown_id', f'frame id 0x{msg.arbitration_id:X} is not mapped')
        message = decoder.message
        if len(msg.data) != message.length:
            raise FrameError('wrong_dlc', f'{message.name} (0x{msg.arbitration_id:X}): '
                             f'{len(msg.data)} data bytes, the DBC says {message.length}')
        try:
            # Without decode_containers, decode returns the signal dict.
            values = cast(dict[str, Any], message.decode(bytes(msg.data), decode_choices=False))
        except (cantools.database.DecodeError, ValueError) as err:
            raise FrameError('undecodable', f'{message.name}: {err}') from None
        return decoder.decode(values, int(round(msg.timestamp * 1e9)))

    def tach_message(self, shaft: str, stamp_s: float, speed_rad_s: float,
                     angle_rad: float = math.nan, counter: int = 0) -> can.Message:
        """Encode one speed frame of ``shaft`` as a python-can Message stamped ``stamp_s``."""
        decoder = self._tach_of[shaft]
        message = decoder.message
        values: dict[str, float] = {s.name: 0 for s in message.signals}
        for name, signal, factor in decoder.shafts:
            if name == shaft:
                values[signal] = speed_rad_s / factor
        if decoder.angle is not None and math.isfinite(angle_rad):
            values[decoder.angle] = (angle_rad % (2.0 * math.pi)) / decoder.angle_factor
            if decoder.angle_valid is not None:
                values[decoder.angle_valid] = 1
        if decoder.counter is not None:
            values[decoder.counter] = counter % decoder.modulus
        return self._can_message(message, values, stamp_s)

    def sample_message(self, sensor: str, stamp_s: float, sequence: int,
                       samples: np.ndarray | Sequence[float]) -> can.Message:
        """
        Encode one accelerometer frame of ``sensor``.

        ``samples`` (samples_per_frame,) in m/s^2, clipped to the signal range
        like a saturated ADC; ``sequence`` taken modulo the counter wrap.
        """
        decoder, channel = self._sensor_of[sensor]
        message = decoder.message
        values: dict[str, float] = {s.name: 0 for s in message.signals}
        scaled = np.asarray(samples, float) / decoder.factor
        values.update(zip(decoder.sample_names, scaled.tolist()))
        if decoder.channel is not None and channel is not None:  # add() pairs the two
            values[decoder.channel] = channel
        if decoder.sequence is not None:
            values[decoder.sequence] = sequence % decoder.modulus
        return self._can_message(message, values, stamp_s)

    @staticmethod
    def _can_message(message: Message, values: dict[str, float], stamp_s: float) -> can.Message:
        # Saturate at the signal range like the sensor's own encoder would.
        for signal in message.signals:
            low, high = signal.minimum, signal.maximum
            if low is not None and high is not None:
                values[signal.name] = min(max(values[signal.name], low), high)
        data = message.encode(values, scaling=True, strict=False)
        return can.Message(timestamp=stamp_s, arbitration_id=message.frame_id,
                           is_extended_id=message.is_extended_frame, is_fd=message.is_fd,
                           bitrate_switch=message.is_fd, data=data)
