"""
comparator_node: live vibration against the prediction; operator alarms; dashboard.

Reads top to bottom as parameters, publishers, subscriptions, callbacks;
the logic is rotor_monitor.comparator. Subscribes ``speed``, ``vibration``,
``model/critical_speeds`` and ``model/campbell``; publishes ``alarms``
(on every level change, at once, and every ``alarm_period_s``),
``vibration/overall`` (every ``overall_period_s`` of message time) and node
health on ``/diagnostics``. Bad messages are counted, never fatal. The
optional Rerun dashboard is fed through a queue, so it never slows the
callbacks.
"""
import sys

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rotor_monitor import messages
from rotor_monitor.alarms import (
    CriticalSpeedConfig, ModelDriftConfig, SensorHealthConfig, SetpointConfig)
from rotor_monitor.comparator import Comparator, ComparatorConfig
from rotor_monitor.diagnostics import TopicCounter, Updater
from rotor_monitor.dsp import SpectrumConfig
from rotor_monitor.records import AlarmStatus, OK, WARN
from rotor_monitor.rerun_view import RerunSinks, RerunView
from rotor_monitor.spin import spin_node
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64MultiArray

# name: (default, description, (low, high) or None); all read-only after start.
PARAMETERS = {
    'reference_shaft': ('', "JointState name of the reference shaft ('' = first entry)", None),
    'orders': ([0.0], 'Orders tracked besides 1x and the prediction orders (0 = none)', None),
    'order_tracks': (True, 'Compute order amplitudes (1x amplitude/phase, dashboard order '
                     'tracks); no alarm uses them', None),
    'nperseg': (4096, 'Samples per FFT segment', (16, 1 << 20)),
    'overlap': (0.5, 'Fraction of a segment shared with the next', (0.0, 0.95)),
    'window': ('hann', 'scipy.signal window name', None),
    'averages': (4, 'Segments in the PSD average', (1, 1000)),
    'band_low_hz': (10.0, 'Low edge of the overall-level band, Hz (ISO 20816: 10)', (0.0, 1e5)),
    'band_high_hz': (1000.0, 'High edge of the overall-level band, Hz', (0.1, 1e5)),
    'dwell_time_s': (10.0, 'Quasi-steady time inside a critical-speed margin before ERROR, s',
                     (0.0, 1e4)),
    'steady_rate_rpm_s': (20.0, 'Speed rate below which the machine dwells (quasi-steady); '
                          'faster is a run-up/coast-down pass, rpm/s', (0.0, 1e5)),
    'max_inside_time_s': (60.0, 'Time inside a critical-speed margin before ERROR at any '
                          'rate, s', (0.1, 1e5)),
    'critical_hysteresis_pct': (1.0, 'Margin exit hysteresis, % of the critical speed',
                                (0.0, 50.0)),
    'critical_off_delay_s': (0.5, 'Time outside before a critical WARN clears, s', (0.0, 1e3)),
    'default_margin_pct': (15.0, 'Margin when the prediction has none, %', (0.0, 100.0)),
    'max_acceleration_rpm_s': (10000.0, 'Faster speed changes are implausible, rpm/s',
                               (1.0, 1e7)),
    'stale_timeout_s': (1.0, 'No data for longer -> STALE, s', (0.01, 1e3)),
    'alert_mm_s': (4.5, 'Vibration alert setpoint, mm/s RMS (ISO 20816-3 zone B/C)',
                   (0.0, 1e4)),
    'danger_mm_s': (7.1, 'Vibration danger setpoint, mm/s RMS (zone C/D)', (0.0, 1e4)),
    'level_hysteresis': (0.05, 'Vibration level hysteresis, fraction of setpoint', (0.0, 0.9)),
    'level_on_delay_s': (1.0, 'Vibration alarm on-delay, s', (0.0, 1e3)),
    'level_off_delay_s': (2.0, 'Vibration alarm off-delay, s', (0.0, 1e3)),
    'passing_multiplier': (2.0, 'Setpoint multiplier inside a critical margin', (1.0, 10.0)),
    'drift_tolerance_pct': (5.0, 'Allowed mode frequency error, %', (0.1, 100.0)),
    'drift_on_delay_s': (10.0, 'Sustained mismatch before model_drift WARN, s', (0.0, 1e4)),
    'full_scale_m_s2': (490.3, 'Accelerometer input range (clipping), m/s^2', (1e-3, 1e7)),
    'flat_ptp_m_s2': (1e-4, 'Peak-to-peak at or below this is flat-lined, m/s^2', (0.0, 1e3)),
    'alarm_period_s': (1.0, 'Heartbeat period of the alarms topic, s', (0.01, 3600.0)),
    'overall_period_s': (0.5, 'Message time between vibration/overall messages, s',
                         (0.0, 3600.0)),
    'rerun_spawn': (False, 'Spawn a local Rerun viewer', None),
    'rerun_serve_grpc': (False, 'Serve the dashboard over gRPC on 127.0.0.1', None),
    'rerun_grpc_port': (9876, 'gRPC port of the Rerun server', (1, 65535)),
    'rerun_save_path': ('', "Save the dashboard to this .rrd file ('' = no)", None),
    'rerun_waterfall_period_s': (2.0, 'Message time between waterfall image updates on the '
                                 'dashboard, s (each one grows a saved .rrd)', (0.0, 3600.0)),
}


def _descriptor(default, description, bounds):
    """Return a read-only ParameterDescriptor with a range for numbers."""
    desc = ParameterDescriptor(description=description, read_only=True)
    if bounds and isinstance(default, float):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    elif bounds and isinstance(default, int) and not isinstance(default, bool):
        desc.integer_range = [IntegerRange(from_value=bounds[0], to_value=bounds[1], step=1)]
    return desc


def comparator_config(p):
    """Return the ComparatorConfig of a {parameter: value} dict (raises ValueError naming it)."""
    return ComparatorConfig(
        reference_shaft=p['reference_shaft'],
        orders=tuple(float(o) for o in p['orders'] if o > 0),
        spectrum=SpectrumConfig(p['nperseg'], p['overlap'], p['window'], p['averages'],
                                (p['band_low_hz'], p['band_high_hz'])),
        critical=CriticalSpeedConfig(
            p['dwell_time_s'], p['critical_hysteresis_pct'], p['critical_off_delay_s'],
            p['default_margin_pct'], p['max_acceleration_rpm_s'], p['stale_timeout_s'],
            steady_rate_rpm_s=p['steady_rate_rpm_s'], max_inside_time_s=p['max_inside_time_s']),
        level=SetpointConfig(p['alert_mm_s'], p['danger_mm_s'], p['level_hysteresis'],
                             p['level_on_delay_s'], p['level_off_delay_s']),
        passing_multiplier=p['passing_multiplier'],
        order_tracks=bool(p['order_tracks']),
        drift=ModelDriftConfig(tolerance_pct=p['drift_tolerance_pct'],
                               on_delay_s=p['drift_on_delay_s']),
        health=SensorHealthConfig(stale_timeout_s=p['stale_timeout_s'],
                                  full_scale_m_s2=p['full_scale_m_s2'],
                                  flat_ptp_m_s2=p['flat_ptp_m_s2']))


class ComparatorNode(Node):
    """Alarms and overall levels from speed, vibration and the latched prediction."""

    def __init__(self, **kwargs):
        """Declare parameters, create publishers and subscriptions."""
        # destroy_node() may run on a node whose parameters were refused half-way
        self.view = None
        super().__init__('comparator_node', **kwargs)
        # -- parameters ----------------------------------------------------
        p = {name: self.declare_parameter(name, default, _descriptor(default, text, bounds)).value
             for name, (default, text, bounds) in PARAMETERS.items()}
        self.comparator = Comparator(comparator_config(p))
        sinks = RerunSinks(p['rerun_spawn'], p['rerun_serve_grpc'], p['rerun_grpc_port'],
                           p['rerun_save_path'])
        self.dashboard_error = ''
        if sinks.enabled:
            try:
                self.view = RerunView(sinks, recording_id=self.get_fully_qualified_name(),
                                      waterfall_period_s=p['rerun_waterfall_period_s'])
            except (RuntimeError, OSError) as exc:  # the monitor runs on without its dashboard
                self.dashboard_error = str(exc)
                self.get_logger().error(f'Rerun dashboard not started: {exc}')
        if self.view is not None and self.view.url:
            self.get_logger().info(f'Rerun dashboard served at {self.view.url}')
        self.alarm_period_ns = int(p['alarm_period_s'] * 1e9)
        self.overall_period_ns = int(p['overall_period_s'] * 1e9)
        # -- publishers ----------------------------------------------------
        self.pub_alarms = self.create_publisher(DiagnosticArray, messages.TOPIC_ALARMS,
                                                messages.ALARM_QOS)
        self.pub_overall = self.create_publisher(DiagnosticArray, messages.TOPIC_OVERALL,
                                                 messages.OVERALL_QOS)
        # -- subscriptions -------------------------------------------------
        self.counters = {t: TopicCounter(t) for t in (
            messages.TOPIC_SPEED, messages.TOPIC_VIBRATION, messages.TOPIC_CRITICAL_SPEEDS,
            messages.TOPIC_CAMPBELL)}
        self.create_subscription(JointState, messages.TOPIC_SPEED, self._on_speed,
                                 messages.SPEED_QOS)
        self.create_subscription(PointCloud2, messages.TOPIC_VIBRATION, self._on_vibration,
                                 messages.VIBRATION_QOS)
        self.create_subscription(Float64MultiArray, messages.TOPIC_CRITICAL_SPEEDS,
                                 self._on_critical_speeds, messages.PREDICTION_QOS)
        self.create_subscription(Float64MultiArray, messages.TOPIC_CAMPBELL,
                                 self._on_campbell, messages.PREDICTION_QOS)
        self._prediction_msgs = {}
        self._published_key = None
        self._published_ns = None
        self._overall_ns = None
        self.internal_errors = 0
        self.create_timer(0.1, self._on_tick)
        self.diagnostics = Updater(self)
        for counter in self.counters.values():
            self.diagnostics.add(f'input {counter.topic}', counter.status)
        self.diagnostics.add('comparator', self._comparator_status)

    # -- callbacks ---------------------------------------------------------
    def _on_speed(self, msg):
        """Critical-speed proximity at once on every speed message."""
        sample = self._decode(messages.TOPIC_SPEED, messages.decode_speed, msg)
        if sample is not None:
            self._handle(self.comparator.on_speed, sample)

    def _on_vibration(self, msg):
        """Spectra, levels, drift and sensor health of one vibration block."""
        block = self._decode(messages.TOPIC_VIBRATION, messages.decode_vibration, msg)
        if block is not None:
            self._handle(self.comparator.on_vibration, block)

    def _on_critical_speeds(self, msg):
        """Keep the latched critical speeds; rebuild the prediction with the Campbell."""
        self._prediction_msgs['critical_speeds'] = msg
        self._rebuild_prediction()

    def _on_campbell(self, msg):
        """Keep the latched Campbell; rebuild the prediction with the critical speeds."""
        self._prediction_msgs['campbell'] = msg
        self._rebuild_prediction()

    def _on_tick(self):
        """Staleness by the node clock (sim time in a replay); alarm heartbeat."""
        self._handle(self.comparator.tick, self.get_clock().now().nanoseconds)

    # -- helpers -----------------------------------------------------------
    def _decode(self, topic, decode, msg):
        """Return the decoded record, or None after counting a malformed message."""
        counter = self.counters[topic]
        counter.received += 1
        try:
            return decode(msg, self.resolve_topic_name(topic))
        except messages.MessageFormatError as exc:
            counter.reject(exc)
            self.get_logger().warning(str(exc), throttle_duration_sec=5.0)
            return None

    def _rebuild_prediction(self):
        """Decode both prediction topics into a Prediction for the comparator."""
        msgs = self._prediction_msgs
        if len(msgs) < 2:
            return
        try:
            prediction = messages.decode_prediction(msgs['critical_speeds'], msgs['campbell'])
        except messages.MessageFormatError as exc:
            self.counters[messages.TOPIC_CAMPBELL].reject(exc)
            return
        self.get_logger().info(f'prediction of {prediction.rig!r}: '
                               f'{len(prediction.critical_speeds)} critical speeds')
        self.diagnostics.hardware_id = prediction.rig
        self._handle(self.comparator.on_prediction, prediction)

    def _handle(self, step, record):
        """Run one comparator step; publish alarms on a level change; feed the dashboard."""
        try:
            out = step(record)
        except Exception as exc:  # noqa: B902 - the monitor must outlive any one message
            self.internal_errors += 1
            self.get_logger().error(f'comparator failed on {type(record).__name__}: {exc!r}',
                                    throttle_duration_sec=5.0)
            return
        now_ns = self.get_clock().now().nanoseconds
        key = self.comparator.level_key()
        if key != self._published_key or self._published_ns is None or \
                now_ns - self._published_ns >= self.alarm_period_ns:
            self.pub_alarms.publish(messages.encode_alarms(
                self.comparator.statuses(), now_ns, self.diagnostics.hardware_id))
            self._published_key, self._published_ns = key, now_ns
        if out.overall:
            stamp = out.overall[-1][0].stamp_ns
            if self._overall_ns is None or not 0 <= stamp - self._overall_ns < \
                    self.overall_period_ns:
                self.pub_overall.publish(messages.encode_overall(
                    out.overall[-1], stamp, self.diagnostics.hardware_id))
                self._overall_ns = stamp
        if self.view is not None:
            if not isinstance(record, int):
                self.view.submit(record)
            if out.spectra or out.events:
                self.view.submit(out)

    def _comparator_status(self):
        """Diagnostics: blocks processed, dashboard drops, internal errors."""
        c = self.comparator
        values = {'blocks_processed': str(c.blocks_processed),
                  'samples_processed': str(c.samples_processed),
                  'internal_errors': str(self.internal_errors),
                  'prediction': c.prediction.rig if c.prediction else 'none'}
        if self.view is not None:
            values['dashboard_dropped'] = str(self.view.dropped)
        if self.dashboard_error:
            values['dashboard_error'] = self.dashboard_error
        level = WARN if self.internal_errors or c.prediction is None or self.dashboard_error \
            else OK
        message = 'waiting for model/* predictions' if c.prediction is None else 'running'
        return AlarmStatus('comparator', level, message, values)

    def destroy_node(self):
        """Flush the dashboard, then destroy the node."""
        if self.view is not None:
            self.view.close()
        return super().destroy_node()


def main(args=None):
    """Run comparator_node until shut down (``ros2 run rotor_monitor comparator_node``)."""
    return spin_node(ComparatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
