"""
comparator_node: live vibration against the prediction; operator alarms; dashboard.

Reads top to bottom as parameters, publishers, subscriptions, callbacks;
the logic is rotor_monitor.analysis.comparator. Subscribes ``speed``, ``vibration``,
the typed ``model/critical_speeds`` and ``model/campbell`` (QoS events counted
on /diagnostics); publishes ``alarms``
(on every level change, at once, and every ``alarm_period_s``),
``vibration/overall`` (every ``overall_period_s`` of message time) and node
health on ``/diagnostics``. Bad messages are counted, never fatal. The
optional Rerun dashboard is fed through a queue, so it never slows the
callbacks.
"""
import sys
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rotor_monitor.analysis.comparator import Comparator
from rotor_monitor.analysis.comparator_params import comparator_config, PARAMETERS
from rotor_monitor.ingest import stamp_window
from rotor_monitor.records import AlarmStatus, OK, WARN
from rotor_monitor.ros import messages
from rotor_monitor.ros.diagnostics import declare_rig_id, QosEventCounter, TopicCounter, Updater
from rotor_monitor.ros.spin import spin_node
from rotor_monitor.views.rerun_view import RerunSinks, RerunView


def _descriptor(default, description, bounds):
    """Return a read-only ParameterDescriptor with a range for numbers."""
    desc = ParameterDescriptor(description=description, read_only=True)
    if bounds and isinstance(default, float):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    elif bounds and isinstance(default, int) and not isinstance(default, bool):
        desc.integer_range = [IntegerRange(from_value=bounds[0], to_value=bounds[1], step=1)]
    return desc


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
        self.rig_id = declare_rig_id(self)
        self.alarm_period_ns = int(p['alarm_period_s'] * 1e9)
        self.overall_period_ns = int(p['overall_period_s'] * 1e9)
        # -- publishers ----------------------------------------------------
        self.qos_events = QosEventCounter(self)
        self.pub_alarms = self.create_publisher(
            DiagnosticArray, messages.TOPIC_ALARMS, messages.ALARM_QOS,
            event_callbacks=self.qos_events.publisher(messages.TOPIC_ALARMS))
        self.pub_overall = self.create_publisher(
            DiagnosticArray, messages.TOPIC_OVERALL, messages.OVERALL_QOS,
            event_callbacks=self.qos_events.publisher(messages.TOPIC_OVERALL))
        # -- subscriptions -------------------------------------------------
        self.counters = {t: TopicCounter(t) for t in (
            messages.TOPIC_SPEED, messages.TOPIC_VIBRATION, messages.TOPIC_CRITICAL_SPEEDS,
            messages.TOPIC_CAMPBELL)}
        for topic, callback, qos in (
                (messages.TOPIC_SPEED, self._on_speed, messages.SPEED_QOS),
                (messages.TOPIC_VIBRATION, self._on_vibration, messages.VIBRATION_QOS),
                (messages.TOPIC_CRITICAL_SPEEDS, self._on_critical_speeds,
                 messages.PREDICTION_QOS),
                (messages.TOPIC_CAMPBELL, self._on_campbell, messages.PREDICTION_QOS)):
            self.create_subscription(messages.topic_class(topic), topic,
                                     callback, qos,
                                     event_callbacks=self.qos_events.subscription(topic))
        self._prediction_msgs = {}
        self._published_key = None
        self._published_ns = None
        self._overall_ns = None
        self.internal_errors = 0
        self.create_timer(0.1, self._on_tick)
        self.diagnostics = Updater(self, hardware_id=self.rig_id)
        for counter in self.counters.values():
            self.diagnostics.add(f'input {counter.topic}', counter.status)
        self.diagnostics.add('comparator', self._comparator_status)
        self.diagnostics.add('qos', self.qos_events.status)

    # -- callbacks ---------------------------------------------------------
    def _on_speed(self, msg):
        """Critical-speed proximity at once on every speed message."""
        sample = self._decode(messages.TOPIC_SPEED, messages.decode_speed, msg)
        if sample is not None:
            self._handle(self.comparator.on_speed, sample, messages.TOPIC_SPEED)

    def _on_vibration(self, msg):
        """Spectra, levels, drift and sensor health of one vibration block."""
        block = self._decode(messages.TOPIC_VIBRATION, messages.decode_vibration, msg)
        if block is not None:
            self._handle(self.comparator.on_vibration, block, messages.TOPIC_VIBRATION)

    def _on_critical_speeds(self, msg):
        """Keep the latched critical speeds (an empty table: none in range); rebuild."""
        if self._decode(messages.TOPIC_CRITICAL_SPEEDS, messages.decode_critical_speeds,
                        msg) is not None:
            self._prediction_msgs['critical_speeds'] = msg
            self._rebuild_prediction()

    def _on_campbell(self, msg):
        """Keep the latched Campbell; rebuild the prediction with the critical speeds."""
        if self._decode(messages.TOPIC_CAMPBELL, messages.decode_campbell, msg) is not None:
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
            self.get_logger().warning(counter.last_error, throttle_duration_sec=5.0)
        except Exception as exc:  # noqa: B902 - the monitor must outlive any one message
            self.internal_errors += 1
            counter.reject(f'{topic}: cannot decode: {exc!r}')
            self.get_logger().error(counter.last_error, throttle_duration_sec=5.0)
        return None

    def _rebuild_prediction(self):
        """Decode both prediction topics (each checked on arrival) into a Prediction."""
        msgs = self._prediction_msgs
        if len(msgs) < 2:
            return
        prediction = messages.decode_prediction(msgs['critical_speeds'], msgs['campbell'])
        self.get_logger().info(f'prediction of {prediction.rig!r}: '
                               f'{len(prediction.critical_speeds)} critical speeds')
        self._handle(self.comparator.on_prediction, prediction)

    def _handle(self, step, record, topic=None):
        """
        Run one comparator step; publish alarms on a level change; feed the dashboard.

        A record the comparator did not use (stamp far off, time backwards,
        NaN speed) is counted as rejected on ``topic``'s counter.
        """
        try:
            out = step(record)
        except Exception as exc:  # noqa: B902 - the monitor must outlive any one message
            self.internal_errors += 1
            self.get_logger().error(f'comparator failed on {type(record).__name__}: {exc!r}',
                                    throttle_duration_sec=5.0)
            return
        if out.rejected and topic is not None:
            self.counters[topic].reject(self._rejection_text(out.rejected, topic, record),
                                        out.rejected)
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

    def _rejection_text(self, kind, topic, record):
        """Return the one-line reason a decoded record of ``topic`` was not used."""
        if kind in (stamp_window.FUTURE, stamp_window.PAST):
            return self.comparator.stamps.describe(kind, topic, record.stamp_ns)
        return f'{topic}: {kind.replace("_", " ")} at header.stamp {record.stamp_ns * 1e-9:.3f} s'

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

    def destroy_node(self) -> None:
        """Flush the dashboard, then destroy the node."""
        if self.view is not None:
            self.view.close()
        super().destroy_node()


def main(args: Optional[list[str]] = None) -> int:
    """Run comparator_node until shut down (``ros2 run rotor_monitor comparator_node``)."""
    return spin_node(ComparatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
