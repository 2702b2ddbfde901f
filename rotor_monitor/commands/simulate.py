"""
``rotor-monitor simulate``: a simulated rig run as CAN frames, a CAN log or a bag.

    rotor-monitor simulate --config CONFIG --profile runup:1000:6000:60s
        [--truth-perturb 5%] (--can-log FILE | --bag DIR | --bus virtual[:CHANNEL])
        [--seed N] [--sample-rate HZ] [--rate X]

The frames go through config/rig.dbc with the channel map of
:func:`rotor_monitor.sim.simulator.channel_map_for` (tach shafts on TACH_1..,
sensors on ACCEL_FD channel ids in config order); the ingest parameters
for the same map are printed, so the ingest node reads the run unchanged.
"""
import argparse
from dataclasses import dataclass
import errno
import math
import sys
import threading
import time
from typing import Any

import can
from rotor_model.errors import RotorModelError
from rotor_model.units import parse_quantity
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.can_codec import ChannelMap, RigCodec
from rotor_monitor.ros.bag_writer import BagRecorder
from rotor_monitor.shipped import config_path
from rotor_monitor.sim.simulator import (
    channel_map_for,
    Excitation,
    PROFILE_HELP,
    RigSimulator,
    run_frames,
)

# 2026-01-01T00:00:00Z: files get fixed time stamps, so a seed gives identical files.
FILE_START_TIME_S = 1767225600.0


def percent(text: str | float) -> float:
    """Return '5%', '0.05' or '-3 %' as a fraction (0.05, 0.05, -0.03)."""
    text = str(text).strip()
    try:
        return float(text[:-1]) / 100.0 if text.endswith('%') else float(text)
    except ValueError:
        raise RotorModelError(f'--truth-perturb {text!r}: give a fraction (0.05) or a '
                              'percentage (5%)') from None


def add_simulation_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options that define a simulated run (shared with ``demo``)."""
    parser.add_argument('--config', default=config_path('example_rig.yaml'),
                        help='rig config YAML (default: the example rig)')
    parser.add_argument('--truth-perturb', default='5%', type=str,
                        help="stiffness change of the simulated 'true rig' (default 5%%)")
    parser.add_argument('--seed', type=int, default=0,
                        help='random seed of the noise (default 0: the same run every time)')
    parser.add_argument('--sample-rate', default='4096 Hz',
                        help='accelerometer sample rate, Hz or a unit string (default 4096 Hz)')
    parser.add_argument('--accel-message', default='ACCEL_FD', choices=('ACCEL_FD', 'ACCEL'),
                        help='rig.dbc accelerometer frame: ACCEL_FD (31 samples, CAN FD) '
                             'or ACCEL (3 samples, classic CAN)')
    parser.add_argument('--noise', default='0.02 m/s^2',
                        help='RMS of the white sensor noise, m/s^2 or a unit string '
                             '(default 0.02 m/s^2)')
    parser.add_argument('--broadband', default='0.05 m/s^2',
                        help='RMS of the random (broadband-excited) response of each mode, '
                             'm/s^2 or a unit string (default 0.05 m/s^2)')


def build_simulation(args: argparse.Namespace) -> tuple[RigSimulator, RigCodec, ChannelMap]:
    """Return (RigSimulator, RigCodec, ChannelMap) for parsed ``args``."""
    rate = parse_quantity(args.sample_rate, 'Hz', '--sample-rate')
    excitation = Excitation(
        noise_rms_m_s2=parse_quantity(args.noise, 'm/s^2', '--noise'),
        broadband_rms_m_s2=parse_quantity(args.broadband, 'm/s^2', '--broadband'))
    simulator = RigSimulator(args.config, percent(args.truth_perturb), rate, excitation,
                             args.seed)
    channel_map = channel_map_for(simulator.config, args.accel_message, rate)
    codec = RigCodec.from_file(config_path('rig.dbc'), channel_map)
    return simulator, codec, channel_map


def ingest_parameters(channel_map: ChannelMap) -> dict[str, Any]:
    """Return the ingest_node parameters (dict) that read this channel map."""
    return {
        'speed_channels': [f'{s}={m}' for s, m, _ in channel_map.speeds],
        'vibration_channels': [f'{s}={m}:{c}' for s, m, c in channel_map.sensors],
        'sample_rate': channel_map.sample_rate_hz,
    }


@dataclass
class Pacing:
    """
    How a live send kept to its schedule (seconds of wall time).

    ``max_lag_s`` the most a frame was sent after its time (its stamp);
    ``skips`` how often the sender fell more than ``max_lag_s`` behind and
    moved the rest of the run on instead (a pause of the simulated rig, as a
    logger that stalled); ``skipped_s`` their total and ``longest_skip_s``
    the longest.
    """

    max_lag_s: float = 0.0
    skips: int = 0
    skipped_s: float = 0.0
    longest_skip_s: float = 0.0

    def text(self) -> str:
        """Return the pacing in one phrase for a summary."""
        line = f'sent at most {self.max_lag_s:.1f} s late'
        if self.skips:
            line += (f', fell behind {self.skips} time{"s" if self.skips != 1 else ""} and '
                     f'moved the run on {self.skipped_s:.1f} s in all (longest '
                     f'{self.longest_skip_s:.1f} s)')
        return line


def send_frames(bus: can.BusABC, frames: list[can.Message], rate: float = 1.0,
                stop: threading.Event | None = None, max_lag_s: float = math.inf,
                pacing: Pacing | None = None) -> int:
    """
    Send ``frames`` on ``bus`` at their time stamps' pace scaled by ``rate`` (0: at once).

    The stamps are moved so the first frame carries the wall time it is sent
    at (their spacing, the sample clock, is kept): the monitor's staleness
    checks compare them with its clock. At ``rate`` > 1 the stamps run ahead
    of the wall clock, below 1 they fall behind it (and go stale). A sender
    that falls behind catches up by sending at once; more than ``max_lag_s``
    (s) behind, it moves the rest of the run (schedule and stamps) on by its
    lag instead, so the stamps it sends are never older than that: the
    monitor sees a pause (a gap), not a stream of old data that is STALE on
    every tick and OK on every message. ``pacing`` (a :class:`Pacing`)
    receives the lag and the moves. Returns the number sent; stops early when
    the ``stop`` Event is set.
    """
    if not frames:
        return 0
    pacing = Pacing() if pacing is None else pacing
    wall0, stamp0 = time.monotonic(), frames[0].timestamp
    shift = time.time() - stamp0
    sent = 0
    for msg in frames:
        if stop is not None and stop.is_set():
            break
        stamp = msg.timestamp
        if rate > 0.0:
            delay = wall0 + (stamp - stamp0) / rate - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
            elif -delay > max_lag_s:
                wall0, shift = wall0 - delay, shift - delay * rate
                pacing.skips += 1
                pacing.skipped_s -= delay
                pacing.longest_skip_s = max(pacing.longest_skip_s, -delay)
            else:
                pacing.max_lag_s = max(pacing.max_lag_s, -delay)
        msg.timestamp = stamp + shift
        bus.send(msg)
        sent += 1
    return sent


# The commands that create a virtual SocketCAN interface (docs/operator-console.md).
VCAN_SETUP = 'sudo modprobe vcan; sudo ip link add dev vcan0 type vcan; sudo ip link set up vcan0'


def socketcan_hint(channel: str, err: BaseException) -> str:
    """Return what a SocketCAN open failure means and what to do (one sentence, no newline)."""
    code = getattr(err, 'errno', None) or getattr(err, 'error_code', None)
    if code == errno.EAFNOSUPPORT:
        cause = 'this kernel has no SocketCAN support (no CAN address family; containers ' \
                'and WSL often lack it)'
    elif code in (errno.ENODEV, errno.ENXIO) or 'No such device' in str(err):
        cause = f'there is no CAN interface {channel!r} on this machine'
    else:
        return f'cannot open ({err})'
    return (f'{cause}; create a virtual one with `{VCAN_SETUP}` (a kernel with the vcan '
            'module), or use --bus virtual[:CHANNEL] (python-can in-process bus, no kernel '
            'support needed)')


def open_bus(spec: str, fd: bool = True) -> can.BusABC:
    """Open 'INTERFACE[:CHANNEL]' (e.g. 'virtual', 'virtual:cell3', 'socketcan:can0')."""
    interface, _, channel = spec.partition(':')
    kwargs: dict[str, Any] = {'preserve_timestamps': True} if interface == 'virtual' else {}
    try:
        return can.Bus(interface=interface, channel=channel or 'rig', fd=fd, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as err:
        reason = socketcan_hint(channel or 'rig', err) if interface == 'socketcan' else \
            f'cannot open ({err})'
        raise RotorModelError(f'--bus {spec!r}: {reason}') from None


def handler(args: argparse.Namespace) -> int:
    """Run ``rotor-monitor simulate``; return the exit status."""
    try:
        simulator, codec, channel_map = build_simulation(args)
        run = simulator.synthesize(args.profile)
        frames = run_frames(run, codec, FILE_START_TIME_S, simulator.config)
        if args.can_log:
            if args.can_log.lower().endswith('.trc') and args.accel_message == 'ACCEL_FD':
                raise RotorModelError('--can-log .trc: python-can writes no CAN FD frames to '
                                      '.trc; use --accel-message ACCEL or .log/.asc/.blf')
            with can.Logger(args.can_log) as logger:
                for msg in frames:
                    logger.on_message_received(msg)
            where = args.can_log
        elif args.bag:
            with BagRecorder(args.bag, args.bag_storage) as bag:
                if args.bag_content == 'frames':
                    for msg in frames:
                        bag.write(msg)
                else:
                    assembler = BlockAssembler(codec)
                    for msg in frames:
                        for record in assembler.feed(msg):
                            bag.write(record)
                    for record in assembler.flush():
                        bag.write(record)
            where = args.bag
        else:
            bus = open_bus(args.bus)
            try:
                print(f'sending {len(frames)} frames on {args.bus} over '
                      f'{run.profile.duration_s / max(args.rate, 1e-9):.0f} s ...',
                      file=sys.stderr)
                send_frames(bus, frames, args.rate, threading.Event())
            finally:
                bus.shutdown()
            where = args.bus
    except RotorModelError as err:
        print(f'rotor-monitor simulate: {err}', file=sys.stderr)
        return 2
    except OSError as err:
        print(f'rotor-monitor simulate: {err}', file=sys.stderr)
        return 2
    params = ingest_parameters(channel_map)
    print(f'{len(frames)} frames, {run.t_s.size} samples x {len(run.sensors)} sensors '
          f'({run.profile.duration_s:g} s) -> {where}')
    print('ingest_node parameters for this run:')
    for key, value in params.items():
        print(f'  {key}: {value}')
    return 0


def register(subparsers: Any) -> None:
    """Add the ``simulate`` sub-command."""
    parser = subparsers.add_parser(
        'simulate', help='simulate a rig run as CAN frames (bus, CAN log or bag)',
        description='A simulated rig run as CAN frames: sent live on a bus, or written as a '
                    'CAN log or a bag.')
    add_simulation_arguments(parser)
    parser.add_argument('--profile', required=True, help=PROFILE_HELP)
    sink = parser.add_mutually_exclusive_group(required=True)
    sink.add_argument('--can-log', help='write a CAN log (.log, .asc, .blf, .trc by suffix)')
    sink.add_argument('--bag', help='write a rosbag2 directory')
    sink.add_argument('--bus', help='send live on INTERFACE[:CHANNEL], e.g. virtual:rig or '
                      'socketcan:vcan0 (see docs/operator-console.md for vcan)')
    parser.add_argument('--bag-content', choices=('topics', 'frames'), default='topics',
                        help='bag of speed/vibration topics or of raw ros2_socketcan frames '
                             '(default topics)')
    parser.add_argument('--bag-storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='rosbag2 storage format (default mcap)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='live send speed: 1 = real time (default), 2 = twice as fast, '
                             '0 = as fast as possible (below 1 the stamps fall behind the '
                             'clock: stale)')
    parser.set_defaults(func=handler)
