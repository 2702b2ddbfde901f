"""
ingest_node: the rig's CAN bus, CAN logs or bags onto the ``speed`` and ``vibration`` topics.

A thin rclpy shell over :class:`~rotor_monitor.ingest.pump.IngestPump`
(source -> DBC decode -> block assembly). Parameters (all read-only; see
config/ingest_node.yaml for a commented example):

* source: ``bus`` | ``log`` | ``bag`` | ``auto`` (from the path suffix);
  interface, channel, bitrate, fd, data_bitrate, bus_options
  (``key=value`` strings passed to the python-can interface);
  path, replay_rate (1.0 recorded timing, 0.0 as fast as possible),
  publish_clock (rosgraph_msgs/Clock on /clock from the recorded time),
  shutdown_at_end (exit when a replay ends), start_delay (s before the
  first read, so subscribers of a fast replay can join), bag_speed_topic,
  bag_vibration_topic.
* dbc, speed_channels (``SHAFT=MESSAGE[.SIGNAL]``), vibration_channels
  (``SENSOR=MESSAGE[:CHANNEL_ID]``), sample_rate (Hz, 0 = DBC attribute),
  the signal names (speed_signal, angle_signal, angle_valid_signal,
  counter_signal, channel_signal, sequence_signal, sample_signal_prefix),
  block_size (samples), frame_id, resync_tolerance (s), speed_timeout (s).
* reconnect_min / reconnect_max (s, back-off after bus errors),
  diagnostics_period (s), stale_timeout (s).
* autostart: configure and activate at once (default True; ``rotor-monitor up``
  sets it False and drives the transitions itself).

A managed (lifecycle) node: *configure* loads the DBC and checks the channel
map (a refusal names the message/signal, shows on /diagnostics and leaves the
node unconfigured), *activate* opens the bus or file and starts reading,
*deactivate* stops and closes it (a new activate reopens it), *cleanup*
forgets the configuration.

Publishes ``speed`` (JointState), ``vibration`` (rotor_monitor_msgs/VibrationBlock,
``sequence`` +1 per block), the node health on ``/diagnostics`` (status
``'<node FQN>: ingest'``, hardware_id the ``rig_id`` parameter; QoS events as
``'<node FQN>: qos'``) (counts of frames, blocks, gaps, duplicates,
out-of-order, unknown ids, wrong DLC, error frames, bus-off, reconnects).
"""
import ast
import threading
import time
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from rotor_model.errors import RotorModelError
from rotor_monitor.ingest.block_assembler import BlockAssembler
from rotor_monitor.ingest.can_codec import ChannelMap, RigCodec, SignalNames
from rotor_monitor.ingest.pump import Backoff, FAILED, IngestPump, RECONNECTING
from rotor_monitor.ingest.sources import open_source
from rotor_monitor.records import AlarmStatus, ERROR, OK, STALE, WARN
from rotor_monitor.ros.diagnostics import declare_rig_id, QosEventCounter, status_name
from rotor_monitor.ros.messages import (
    encode_alarms,
    encode_speed,
    encode_vibration_typed,
    ns_to_stamp,
    SPEED_QOS,
    topic_class,
    TOPIC_DIAGNOSTICS,
    TOPIC_SPEED,
    TOPIC_VIBRATION,
    VIBRATION_QOS,
)
from rotor_monitor.ros.spin import init_with_stop_event
from rotor_monitor.shipped import config_path

# Fault counters whose growth turns the diagnostics to WARN.
FAULT_KEYS = ('sequence_gaps', 'duplicates', 'out_of_order', 'resyncs', 'unknown_id',
              'wrong_dlc', 'unknown_channel', 'error_frame', 'remote_frame', 'undecodable',
              'bus_errors', 'tach_missing')


def _option_value(text):
    """Return a bus option value as a Python literal (number, bool) or the plain string."""
    lowered = text.lower()
    if lowered in ('true', 'false'):
        return lowered == 'true'
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


PARAMETERS = (
    # name, default, description
    ('source', 'bus', 'bus | log | bag | auto (auto: from the path suffix)'),
    ('interface', 'virtual', 'python-can interface: socketcan, virtual, pcan, vector, kvaser...'),
    ('channel', 'rig', 'python-can channel, e.g. can0'),
    ('bitrate', 500000, 'nominal bit rate in bit/s (0: keep the interface setting)'),
    ('fd', False, 'open the bus in CAN FD mode'),
    ('data_bitrate', 2000000, 'CAN FD data-phase bit rate in bit/s'),
    ('bus_options', Parameter.Type.STRING_ARRAY, 'key=value options of the interface'),
    ('path', '', 'CAN log file or bag to replay'),
    ('replay_rate', 1.0, 'replay speed: 1.0 recorded timing, 0.0 as fast as possible'),
    ('publish_clock', False, 'publish /clock from the recorded time (use_sim_time)'),
    ('shutdown_at_end', False, 'exit when a replay has finished'),
    ('start_delay', 0.0, 's to wait before reading (lets subscribers of a fast replay join)'),
    ('bag_speed_topic', 'speed', 'JointState topic read from a bag'),
    ('bag_vibration_topic', 'vibration',
     'vibration topic read from a bag (VibrationBlock or legacy PointCloud2)'),
    ('dbc', '', 'DBC file (default: the shipped config/rig.dbc)'),
    ('speed_channels', Parameter.Type.STRING_ARRAY, 'SHAFT=MESSAGE[.SIGNAL]; first = reference'),
    ('vibration_channels', Parameter.Type.STRING_ARRAY, 'SENSOR=MESSAGE[:CHANNEL_ID]'),
    ('sample_rate', 0.0, 'accelerometer sample rate in Hz (0: DBC SampleRate attribute)'),
    ('speed_signal', 'ShaftSpeed', 'speed signal name (rpm, rad/s or Hz in the DBC)'),
    ('angle_signal', 'ShaftAngle', 'shaft angle signal name, used when present'),
    ('angle_valid_signal', 'AngleValid', 'angle-valid flag signal name, used when present'),
    ('counter_signal', 'Counter', 'tach rolling counter signal name, used when present'),
    ('channel_signal', 'Channel', 'accelerometer channel id signal name'),
    ('sequence_signal', 'Sequence', 'accelerometer sequence counter signal name'),
    ('sample_signal_prefix', 'Sample', 'prefix of the sample signals, in natural order'),
    ('block_size', 1024, 'samples per published vibration block'),
    ('frame_id', 'rig', 'frame_id of the vibration blocks'),
    ('resync_tolerance', 0.05, 's a frame may be off its sample clock before a re-anchor'),
    ('speed_timeout', 0.5, 's after which a shaft reading is too old for a speed sample'),
    ('reconnect_min', 0.5, 's before the first reconnect after a bus error'),
    ('reconnect_max', 10.0, 's cap of the doubling reconnect back-off'),
    ('diagnostics_period', 1.0, 's between /diagnostics messages'),
    ('stale_timeout', 2.0, 's without data before the diagnostics go STALE'),
    ('autostart', True, 'configure and activate at start (False: a lifecycle manager does)'),
)


class IngestNode(LifecycleNode):
    """The managed ingest node (see the module docstring for parameters and topics)."""

    def __init__(self, **kwargs):
        super().__init__('ingest_node', **kwargs)
        for name, default, description in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, read_only=True,
                type=ParameterType.PARAMETER_STRING_ARRAY
                if default is Parameter.Type.STRING_ARRAY else ParameterType.PARAMETER_NOT_SET))
        # An unset string-array parameter is uninitialised: read it as empty.
        empty = Parameter('empty', Parameter.Type.STRING_ARRAY, [])
        p = {name: self.get_parameter_or(name, empty).value for name, _, _ in PARAMETERS}
        self.params = p
        self.rig_id = declare_rig_id(self)
        self.qos_events = QosEventCounter(self)
        self.speed_pub, self.vibration_pub = (
            self.create_publisher(topic_class(topic), topic, qos,
                                  event_callbacks=self.qos_events.publisher(topic))
            for topic, qos in ((TOPIC_SPEED, SPEED_QOS), (TOPIC_VIBRATION, VIBRATION_QOS)))
        self._sequence = 0
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, 10)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10) \
            if p['publish_clock'] else None
        self._last_clock_ns = 0
        self.config_error = ''
        self.pump = None
        self.lifecycle = 'unconfigured'
        self._previous = {}
        self._previous_wall = time.monotonic()
        self.create_timer(float(p['diagnostics_period']), self._publish_diagnostics)
        self._starter = None
        if p['autostart'] and self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    # -- lifecycle transitions -------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load the DBC and check the channel map; FAILURE (reason on /diagnostics) if bad."""
        try:
            self.pump = self._make_pump(self.params)
        except RotorModelError as err:
            # Reported in diagnostics; the node stays up so the operator sees why.
            self.config_error = str(err)
            self.get_logger().error(self.config_error)
            return TransitionCallbackReturn.FAILURE
        self.config_error, self.lifecycle = '', 'inactive'
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the bus or file and start reading (after ``start_delay``)."""
        if self._starter is not None:  # this pump ran before; a stopped pump does not restart
            self.pump = self._make_pump(self.params)
        self._starter = threading.Timer(max(0.0, float(self.params['start_delay'])),
                                        self.pump.start)
        self._starter.daemon = True
        self._starter.start()
        self.lifecycle = 'active'
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop reading and close the bus or file."""
        self._stop_pump()
        self.lifecycle = 'inactive'
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Forget the configuration (the DBC and channel map are loaded again on configure)."""
        self._stop_pump()
        self.pump, self.lifecycle = None, 'unconfigured'
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop reading before the node goes away."""
        self._stop_pump()
        self.lifecycle = 'finalized'
        return TransitionCallbackReturn.SUCCESS

    def _stop_pump(self):
        if self._starter is not None:
            self._starter.cancel()
            self._starter.join()
        if self.pump is not None:
            self.pump.stop()

    def _make_pump(self, p):
        names = SignalNames(
            speed=p['speed_signal'], angle=p['angle_signal'],
            angle_valid=p['angle_valid_signal'], counter=p['counter_signal'],
            channel=p['channel_signal'], sequence=p['sequence_signal'],
            sample_prefix=p['sample_signal_prefix'])
        channel_map = ChannelMap.parse(p['speed_channels'], p['vibration_channels'],
                                       float(p['sample_rate']), names)
        codec = RigCodec.from_file(p['dbc'] or config_path('rig.dbc'), channel_map)
        if int(p['block_size']) < 1:
            raise RotorModelError(f'block_size={p["block_size"]}: must be >= 1 sample')
        assembler = BlockAssembler(codec, int(p['block_size']), p['frame_id'],
                                   float(p['resync_tolerance']), float(p['speed_timeout']))
        options = {}
        for entry in p['bus_options']:
            key, sep, value = entry.partition('=')
            if not sep or not key.strip():
                raise RotorModelError(f'bus_options entry {entry!r}: expected key=value')
            options[key.strip()] = _option_value(value.strip())

        def source():
            return open_source(
                p['source'], p['path'], float(p['replay_rate']), p['interface'], p['channel'],
                int(p['bitrate']) or None, bool(p['fd']), int(p['data_bitrate']) or None,
                p['bag_speed_topic'], p['bag_vibration_topic'], **options)

        return IngestPump(
            source, assembler, self._publish_speed, self._publish_vibration,
            self._publish_clock if self.clock_pub is not None else None,
            log=self.get_logger().warning,
            backoff=Backoff(float(p['reconnect_min']), float(p['reconnect_max'])))

    def _publish_speed(self, sample):
        self.speed_pub.publish(encode_speed(sample))

    def _publish_vibration(self, block):
        self.vibration_pub.publish(encode_vibration_typed(block, self._sequence))
        self._sequence += 1

    def _publish_clock(self, time_ns):
        # 100 Hz of recorded time is enough for timers and keeps /clock cheap.
        if time_ns - self._last_clock_ns >= 10_000_000 or time_ns < self._last_clock_ns:
            self._last_clock_ns = time_ns
            self.clock_pub.publish(Clock(clock=ns_to_stamp(time_ns)))

    def health(self) -> AlarmStatus:
        """Return the AlarmStatus of the node: state, counts, rates and the last fault."""
        if self.config_error:
            return AlarmStatus('ingest', ERROR, f'configuration error: {self.config_error}',
                               {'lifecycle': self.lifecycle})
        if self.pump is None or self.lifecycle != 'active':
            return AlarmStatus('ingest', STALE, f'not reading: node {self.lifecycle}',
                               {'lifecycle': self.lifecycle})
        counters = self.pump.counters.as_dict()
        now = time.monotonic()
        elapsed = max(now - self._previous_wall, 1e-9)
        grown = [k for k in FAULT_KEYS if counters[k] > self._previous.get(k, 0)]
        frame_rate = (counters['frames'] - self._previous.get('frames', 0)) / elapsed
        bus_off = counters['bus_off'] > self._previous.get('bus_off', 0)
        self._previous, self._previous_wall = counters, now
        state = self.pump.state
        last = self.pump.last_item_wall
        if state == FAILED or bus_off:
            level, message = ERROR, self.pump.error or 'bus off'
        elif self.pump.done:
            level, message = OK, 'replay finished'
        elif last is None or now - last > float(self.params['stale_timeout']):
            level, message = STALE, f'no data from the source ({state})'
        elif state == RECONNECTING or grown:
            level, message = WARN, self.pump.error or 'bad traffic: ' + ', '.join(grown)
        else:
            level, message = OK, 'receiving'
        values = {'lifecycle': self.lifecycle, 'state': state,
                  'source': self.pump.source.name if self.pump.source else self.params['source'],
                  'frames_per_s': f'{frame_rate:.1f}'}
        values.update({k: str(v) for k, v in counters.items()})
        values['last_fault'] = self.pump.assembler.last_fault
        return AlarmStatus('ingest', level, message, values)

    def _publish_diagnostics(self):
        stamp_ns = self.get_clock().now().nanoseconds
        statuses = [self.health(), self.qos_events.status()]
        for status in statuses:
            status.source = status_name(self, status.source)
        self.diagnostics_pub.publish(encode_alarms(statuses, stamp_ns, self.rig_id))

    @property
    def finished(self) -> bool:
        """Return whether a replay is over and the node was asked to exit at its end."""
        return bool(self.params['shutdown_at_end']) and (
            bool(self.config_error) or self.pump is not None and self.pump.done)

    def destroy_node(self) -> None:
        """Stop the ingest thread, then destroy the node."""
        self._stop_pump()
        super().destroy_node()


def main(args: Optional[list[str]] = None) -> int:
    """Run the ingest node until Ctrl-C (or the end of a replay with shutdown_at_end)."""
    stop = init_with_stop_event(args)
    node = IngestNode()
    try:
        while rclpy.ok() and not stop.is_set() and not node.finished:
            rclpy.spin_once(node, timeout_sec=0.2)
        node._publish_diagnostics()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0 if node.pump is not None and node.pump.state != FAILED else 1
