"""
model_node: publishes the rig's predicted critical speeds, Campbell diagram and modes.

Reads top to bottom as parameters, publishers, callbacks; the analysis is
rotor_monitor.analysis.prediction. Publishes ``model/critical_speeds`` and
``model/campbell`` (latched) at start and whenever a parameter or the rig
config file changes. An update that fails (bad parameter, bad config) is
rejected with the reason, the last good prediction stays published, and
the rejection shows on ``/diagnostics``. ``model/modes`` follows the
running speed (``speed`` topic), interpolated from the Campbell data. The
three are the typed rotor_monitor_msgs messages (messages.TOPIC_TYPES).
"""
import hashlib
import math
import os
import sys
import time
from typing import Optional

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rotor_model.errors import RotorModelError
from rotor_model.units import RPM_PER_RAD_S
from rotor_monitor.analysis.prediction import compute_prediction, modes_at
from rotor_monitor.records import AlarmStatus, ERROR, OK, WARN
from rotor_monitor.ros import messages
from rotor_monitor.ros.diagnostics import (
    declare_rig_id,
    QosEventCounter,
    rig_id_of,
    TopicCounter,
    Updater,
)
from rotor_monitor.ros.spin import spin_node

PREDICTION_PARAMETERS = ('config', 'speed_min_rpm', 'speed_max_rpm', 'orders', 'n_modes',
                         'n_speeds')


def _float_range(lo, hi):
    """Return a FloatingPointRange descriptor list [lo, hi]."""
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


class ModelNode(Node):
    """Latched predictions of one rig; modes at the running speed."""

    def __init__(self, **kwargs):
        """Declare parameters, compute the first prediction, start publishing."""
        super().__init__('model_node', **kwargs)
        # -- parameters ----------------------------------------------------
        self.declare_parameter('config', '', ParameterDescriptor(
            description='Rig config YAML path (rotor_model format).'))
        self.declare_parameter('speed_min_rpm', 0.0, ParameterDescriptor(
            description='Lowest reference-shaft speed of the Campbell grid, rpm.',
            floating_point_range=_float_range(0.0, 1e6)))
        self.declare_parameter('speed_max_rpm', 0.0, ParameterDescriptor(
            description='Highest Campbell speed, rpm; 0.0 = 1.30 x the operating maximum.',
            floating_point_range=_float_range(0.0, 1e6)))
        self.declare_parameter('orders', [], ParameterDescriptor(
            description='Order lines (multiples of the reference speed); [] = the config '
                        'orders (engine orders, 1x, U-joint 2x).', dynamic_typing=True))
        self.declare_parameter('n_modes', 8, ParameterDescriptor(
            description='Tracked modes.', integer_range=[IntegerRange(
                from_value=1, to_value=60, step=1)]))
        self.declare_parameter('n_speeds', 41, ParameterDescriptor(
            description='Campbell grid points.', integer_range=[IntegerRange(
                from_value=2, to_value=401, step=1)]))
        self.declare_parameter('reference_shaft', '', ParameterDescriptor(
            description="JointState name of the reference shaft ('' = first entry)."))
        self.declare_parameter('modes_period_s', 0.1, ParameterDescriptor(
            description='Least message time between model/modes publications, s.',
            floating_point_range=_float_range(0.0, 3600.0)))
        self.declare_parameter('watch_period_s', 1.0, ParameterDescriptor(
            description='How often the config file is checked for changes, s (0 = never).',
            floating_point_range=_float_range(0.0, 3600.0)))
        self.rig_id = declare_rig_id(self)
        # -- publishers ----------------------------------------------------
        self.qos_events = QosEventCounter(self)
        self.pub_critical, self.pub_campbell, self.pub_modes = (
            self.create_publisher(
                messages.topic_class(topic), topic, messages.PREDICTION_QOS,
                event_callbacks=self.qos_events.publisher(topic))
            for topic in (messages.TOPIC_CRITICAL_SPEEDS, messages.TOPIC_CAMPBELL,
                          messages.TOPIC_MODES))
        self.prediction = None
        self.computed_s = math.nan
        self.rejections = 0
        self.last_rejection = ''
        self.speed_counter = TopicCounter(messages.TOPIC_SPEED)
        self._last_modes_ns = None
        self._config_version = None
        self._update(self._values({}))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # -- subscriptions, timers, diagnostics ----------------------------
        self.create_subscription(
            messages.topic_class(messages.TOPIC_SPEED), messages.TOPIC_SPEED,
            self._on_speed, messages.SPEED_QOS,
            event_callbacks=self.qos_events.subscription(messages.TOPIC_SPEED))
        period = self.get_parameter('watch_period_s').value
        if period > 0:
            self.create_timer(period, self._watch_config)
        self.diagnostics = Updater(self, hardware_id=self._rig_id)
        self.diagnostics.add('prediction', self._prediction_status)
        self.diagnostics.add(f'input {messages.TOPIC_SPEED}', self.speed_counter.status)
        self.diagnostics.add('qos', self.qos_events.status)

    # -- callbacks ---------------------------------------------------------
    def _on_set_parameters(self, params):
        """Accept a parameter change only if the prediction it asks for can be computed."""
        changed = {p.name: p.value for p in params}
        if not set(changed) & set(PREDICTION_PARAMETERS):
            return SetParametersResult(successful=True)
        reason = self._update(self._values(changed))
        return SetParametersResult(successful=reason == '', reason=reason)

    def _watch_config(self):
        """Recompute when the rig config file changes (modification time, size or inode)."""
        path = self.get_parameter('config').value
        version = _file_version(path)
        if version is not None and version != self._config_version:
            # Each version of the file is tried once: a broken edit is rejected once.
            self.get_logger().info(f'{path} changed; recomputing the prediction')
            self._update(self._values({}))

    def _on_speed(self, msg):
        """Publish the modes at the running speed (throttled by message time)."""
        self.speed_counter.received += 1
        try:
            sample = messages.decode_speed(msg, self.resolve_topic_name(messages.TOPIC_SPEED))
            ref = self.get_parameter('reference_shaft').value
            if ref and ref not in sample.names:
                raise messages.MessageFormatError(
                    f'speed: reference_shaft {ref!r} not in names {sample.names}')
        except messages.MessageFormatError as exc:
            self.speed_counter.reject(exc)
            return
        if self.prediction is None or not sample.names:
            return
        omega = float(sample.velocity_rad_s[sample.names.index(ref) if ref else 0])
        period_ns = self.get_parameter('modes_period_s').value * 1e9
        if not math.isfinite(omega) or (self._last_modes_ns is not None and 0 <= (
                sample.stamp_ns - self._last_modes_ns) < period_ns):
            return
        self._last_modes_ns = sample.stamp_ns
        self.pub_modes.publish(messages.encode_modes_typed(
            modes_at(self.prediction, omega * RPM_PER_RAD_S), sample.stamp_ns))

    # -- prediction --------------------------------------------------------
    def _values(self, changed):
        """Return the prediction parameters: current values overridden by ``changed``."""
        values = {name: self.get_parameter(name).value for name in PREDICTION_PARAMETERS}
        values.update({k: v for k, v in changed.items() if k in PREDICTION_PARAMETERS})
        return values

    def _update(self, values):
        """Compute and publish a prediction; return '' or the rejection reason."""
        start = time.perf_counter()
        # Recorded before trying: a version that is rejected is not tried again every period.
        self._config_version = _file_version(values['config']) if values['config'] else None
        try:
            # rcl's YAML parser hands an empty list (`orders: []`) over as an unset parameter.
            orders = [] if values['orders'] is None else values['orders']
            if isinstance(orders, (str, bytes, bool)) or not hasattr(orders, '__iter__') or any(
                    isinstance(o, bool) or not isinstance(o, (int, float)) for o in orders):
                raise RotorModelError(f'orders={orders!r}: must be a list of numbers > 0')
            if not values['config']:
                raise RotorModelError("parameter 'config' is empty: set the rig config path")
            lo, hi = values['speed_min_rpm'], values['speed_max_rpm']
            speed_range = None if hi == 0.0 else (lo, hi)
            prediction = compute_prediction(
                values['config'], speed_range, [float(o) for o in orders] or None,
                int(values['n_modes']), int(values['n_speeds']))
            with open(values['config'], 'rb') as file:
                prediction.config_sha256 = hashlib.sha256(file.read()).hexdigest()
        except (RotorModelError, ValueError, TypeError, OSError, RecursionError,
                MemoryError) as exc:
            # Whatever a broken file or parameter raises, the node and its last good
            # prediction outlive it; the reason (one line, bounded) goes to /diagnostics.
            self.rejections += 1
            text = str(exc) if isinstance(exc, (RotorModelError, ValueError)) else \
                f'{type(exc).__name__}: {exc}'
            self.last_rejection = text if len(text) <= 500 else text[:500] + '...'
            kept = 'keeping the last good prediction' if self.prediction else 'no prediction'
            self.get_logger().error(f'prediction update rejected ({kept}): {self.last_rejection}')
            return self.last_rejection
        self.prediction = prediction
        self.computed_s = time.perf_counter() - start
        self.last_rejection = ''
        critical_msg, campbell_msg = messages.encode_prediction_typed(
            prediction, self.get_clock().now().nanoseconds)
        self.pub_critical.publish(critical_msg)
        self.pub_campbell.publish(campbell_msg)
        self.get_logger().info(
            f'published prediction of {prediction.rig!r}: {len(prediction.critical_speeds)} '
            f'critical speeds, {len(prediction.campbell.modes)} modes ({self.computed_s:.2f} s)')
        return ''

    def _rig_id(self):
        """Return the short rig id: parameter ``rig_id``, else the config file stem."""
        return self.rig_id or rig_id_of(self.get_parameter('config').value)

    def _prediction_status(self):
        """Diagnostics: OK with a prediction, WARN after a rejected update, ERROR without."""
        values = {'rejected_updates': str(self.rejections), 'last_rejection': self.last_rejection,
                  'config': self.get_parameter('config').value}
        if self.prediction is None:
            return AlarmStatus('prediction', ERROR, f'no prediction: {self.last_rejection}',
                               values)
        values.update({'rig': self.prediction.rig,
                       'critical_speeds': str(len(self.prediction.critical_speeds)),
                       'modes': str(len(self.prediction.campbell.modes)),
                       'compute_time_s': f'{self.computed_s:.3f}'})
        if self.last_rejection:
            return AlarmStatus('prediction', WARN, 'update rejected, last good prediction kept: '
                               + self.last_rejection, values)
        return AlarmStatus('prediction', OK, 'prediction published', values)


def _file_version(path):
    """Return (mtime ns, size, inode) of ``path``, None if it cannot be read."""
    try:
        info = os.stat(path)
    except (OSError, ValueError):
        return None
    return info.st_mtime_ns, info.st_size, info.st_ino


def main(args: Optional[list[str]] = None) -> int:
    """Run model_node until shut down (``ros2 run rotor_monitor model_node``)."""
    return spin_node(ModelNode, args)


if __name__ == '__main__':
    sys.exit(main())
