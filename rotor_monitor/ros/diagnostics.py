"""
Node health on ``/diagnostics``: a small stand-in for diagnostic_updater.

diagnostic_updater has no Python wheel, so this publishes the same
diagnostic_msgs/DiagnosticArray once per period and on demand. One naming
scheme for every node: status ``name`` ``'<fully qualified node name>: <task>'``
(e.g. ``'/cell3/comparator_node: input vibration'``), so two test cells in
their own namespaces never share a row in rqt_runtime_monitor or
diagnostic_aggregator; ``hardware_id`` the short rig id (parameter
``rig_id``, default the rig config's file stem, e.g. ``smearf_4hp``). Each
task is a callable returning an AlarmStatus; a task that raises is reported
as ERROR with the exception text instead of stopping the node.
:class:`QosEventCounter` counts the QoS events of a node's publishers and
subscriptions (incompatible QoS or type, deadline missed, liveliness lost,
messages lost) and says which side to change.
"""
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Union

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSPolicyKind, ReliabilityPolicy
from rotor_monitor.records import AlarmStatus, ERROR, OK, WARN
from rotor_monitor.ros.messages import encode_alarms, TOPIC_DIAGNOSTICS, TOPIC_TYPES

# Longest rejection reason kept and shown (a 50 MB frame_id must not be kept or echoed whole).
MAX_REASON_CHARS = 300


@dataclass
class TopicCounter:
    """
    Messages received and rejected on one topic, with the last rejection reason.

    ``malformed`` messages that do not decode; ``rejected`` kind -> count of
    decoded messages the monitor could not use (e.g. 'future_stamp',
    'time_backwards', 'nonfinite').
    """

    topic: str
    received: int = 0
    malformed: int = 0
    last_error: str = ''
    rejected: dict = field(default_factory=dict)

    def reject(self, error: object, kind: str = 'malformed') -> None:
        """Count one message that could not be used (``kind`` of rejection), remembering why."""
        if kind == 'malformed':
            self.malformed += 1
        else:
            self.rejected[kind] = self.rejected.get(kind, 0) + 1
        text = str(error)
        self.last_error = text if len(text) <= MAX_REASON_CHARS else \
            text[:MAX_REASON_CHARS] + f'... ({len(text)} characters)'

    @property
    def total_rejected(self) -> int:
        """Return every rejection of this topic (malformed or unusable)."""
        return self.malformed + sum(self.rejected.values())

    def status(self) -> AlarmStatus:
        """Return an AlarmStatus: WARN while some messages were rejected, else OK."""
        n = self.total_rejected
        level = WARN if n else OK
        message = f'{n} rejected: {self.last_error}' if n else 'ok'
        values = {'received': str(self.received), 'malformed': str(self.malformed)}
        values.update((kind, str(count)) for kind, count in sorted(self.rejected.items()))
        return AlarmStatus(f'topic {self.topic}', level, message, values)


def rig_id_of(config_path: str) -> str:
    """Return the short rig id of a rig config path: its file stem ('' for no path)."""
    return Path(config_path).stem if config_path else ''


def declare_rig_id(node: Node) -> str:
    """Declare the read-only ``rig_id`` parameter on ``node``; return its value."""
    return str(node.declare_parameter('rig_id', '', ParameterDescriptor(
        description="Short rig id, the hardware_id on /diagnostics ('' = the rig config's "
                    'file stem where the node has one).', read_only=True)).value)


def status_name(node: Node, task: str) -> str:
    """Return the /diagnostics status name of ``task`` of ``node``: '<node FQN>: <task>'."""
    return f'{node.get_fully_qualified_name()}: {task}'


class Updater:
    """
    Publish the statuses of registered tasks on /diagnostics every ``period_s``.

    ``hardware_id`` the rig id, a string or a callable returning it (read at
    every update, so a node whose rig changes reports the new one).
    """

    def __init__(self, node, period_s: float = 1.0,
                 hardware_id: Union[str, Callable[[], str]] = '') -> None:
        """Create the publisher and timer on ``node``."""
        self._node = node
        self._tasks = []
        self.hardware_id = hardware_id
        self._pub = node.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, 10)
        self._timer = node.create_timer(float(period_s), self.update)

    def add(self, name: str, task: Callable[[], AlarmStatus]) -> None:
        """Register ``task() -> AlarmStatus`` under ``name``."""
        self._tasks.append((name, task))

    def statuses(self) -> list:
        """Run every task; return their AlarmStatus, named '<node FQN>: <task>'."""
        statuses = []
        for name, task in self._tasks:
            try:
                status = task()
            except Exception as exc:  # noqa: B902 - a broken task is reported, never fatal
                status = AlarmStatus(name, ERROR, f'diagnostic task failed: {exc!r}')
            status.source = status_name(self._node, name)
            statuses.append(status)
        return statuses

    def update(self) -> None:
        """Run every task and publish one DiagnosticArray."""
        hardware_id = self.hardware_id() if callable(self.hardware_id) else self.hardware_id
        now_ns = self._node.get_clock().now().nanoseconds
        self._pub.publish(encode_alarms(self.statuses(), now_ns, hardware_id))


# QoS events counted per endpoint (rclpy event callbacks).
QOS_EVENTS = ('incompatible_qos', 'incompatible_type', 'deadline_missed', 'liveliness_lost',
              'message_lost')


@dataclass
class _Endpoint:
    """QoS event counts of one publisher or subscription of ``topic`` (relative name)."""

    topic: str
    kind: str  # 'publisher' | 'subscription'
    counts: dict = field(default_factory=lambda: dict.fromkeys(QOS_EVENTS, 0))
    last_policy: str = ''


def _fqn(info) -> str:
    """Return the fully qualified node name of a TopicEndpointInfo."""
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


class QosEventCounter:
    """
    Count the QoS events of a node's endpoints; one /diagnostics task says what to change.

    Pass ``event_callbacks=counter.subscription(topic)`` (or ``.publisher``)
    to create_subscription / create_publisher. Incompatible QoS is the usual
    case: a CAN driver or DAQ publishing with the sensor-data profile
    (BEST_EFFORT) never matches a RELIABLE subscription, and without this
    the only symptom is STALE. The status names the peer endpoints (from
    the ROS graph), their policy and which side to change.
    """

    def __init__(self, node) -> None:
        """Count events of endpoints of ``node``."""
        self._node = node
        self._endpoints = {}

    def _endpoint(self, topic: str, kind: str) -> _Endpoint:
        return self._endpoints.setdefault((kind, topic), _Endpoint(topic, kind))

    @staticmethod
    def _count(endpoint: _Endpoint, event: str) -> Callable[[object], None]:
        def callback(info: object) -> None:
            endpoint.counts[event] += max(1, int(getattr(info, 'total_count_change', 1) or 1))
            kind = getattr(info, 'last_policy_kind', None)
            if kind is not None:
                endpoint.last_policy = QoSPolicyKind(kind).name
        return callback

    @staticmethod
    def _liveliness_changed(endpoint: _Endpoint) -> Callable[[object], None]:
        def callback(info: object) -> None:
            # A publisher that stopped asserting liveliness counts, not one that joined.
            lost = int(getattr(info, 'not_alive_count_change', 0))
            if lost > 0:
                endpoint.counts['liveliness_lost'] += lost
        return callback

    def subscription(self, topic: str) -> SubscriptionEventCallbacks:
        """Return the event callbacks of the subscription of ``topic``."""
        e = self._endpoint(topic, 'subscription')
        return SubscriptionEventCallbacks(
            deadline=self._count(e, 'deadline_missed'),
            incompatible_qos=self._count(e, 'incompatible_qos'),
            liveliness=self._liveliness_changed(e),
            message_lost=self._count(e, 'message_lost'),
            incompatible_type=self._count(e, 'incompatible_type'))

    def publisher(self, topic: str) -> PublisherEventCallbacks:
        """Return the event callbacks of the publisher of ``topic``."""
        e = self._endpoint(topic, 'publisher')
        return PublisherEventCallbacks(
            deadline=self._count(e, 'deadline_missed'),
            liveliness=self._count(e, 'liveliness_lost'),
            incompatible_qos=self._count(e, 'incompatible_qos'),
            incompatible_type=self._count(e, 'incompatible_type'))

    def total(self) -> int:
        """Return the QoS events counted over every endpoint."""
        return sum(sum(e.counts.values()) for e in self._endpoints.values())

    def _advice(self, e: _Endpoint) -> str:
        """Return one line: what happened on endpoint ``e`` and which side to change."""
        node = self._node
        me = node.get_fully_qualified_name()
        topic = node.resolve_topic_name(e.topic)
        publishers = node.get_publishers_info_by_topic(topic)
        subscribers = node.get_subscriptions_info_by_topic(topic)
        mine = [p for p in (subscribers if e.kind == 'subscription' else publishers)
                if _fqn(p) == me]
        peers = [p for p in (publishers if e.kind == 'subscription' else subscribers)
                 if _fqn(p) != me]
        expected = TOPIC_TYPES.get(e.topic, 'its type')
        if e.counts['incompatible_type']:
            others = sorted({p.topic_type for p in peers} - {expected}) or ['another type']
            who = ', '.join(sorted(_fqn(p) for p in peers)) or 'a peer'
            return (f'{topic}: {who} uses {", ".join(others)}, {me} uses {expected}; change '
                    'the peer to the rotor_monitor_msgs type (see docs/ros-interfaces.md)')
        if e.counts['incompatible_qos']:
            ours = mine[0].qos_profile.reliability if mine else None
            best_effort = [_fqn(p) for p in peers
                           if p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT]
            reliable = [_fqn(p) for p in peers
                        if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE]
            if e.kind == 'subscription' and ours == ReliabilityPolicy.RELIABLE and best_effort:
                return (f'{topic}: publisher {", ".join(sorted(best_effort))} offers '
                        f'BEST_EFFORT, {me} subscribes RELIABLE; set the driver to RELIABLE')
            if e.kind == 'publisher' and ours == ReliabilityPolicy.BEST_EFFORT and reliable:
                return (f'{topic}: subscriber {", ".join(sorted(reliable))} requests '
                        f'RELIABLE, {me} publishes BEST_EFFORT; set that subscriber to '
                        'BEST_EFFORT')
            peer = 'publisher' if e.kind == 'subscription' else 'subscriber'
            return (f'{topic}: a {peer} is incompatible with {me} in QoS policy '
                    f'{e.last_policy or "unknown"}; set the {peer} to the profile in '
                    'docs/ros-interfaces.md')
        if e.counts['deadline_missed']:
            return f'{topic}: deadline missed; the publisher is slower than the deadline'
        if e.counts['liveliness_lost']:
            return f'{topic}: a publisher lost liveliness (driver stopped or stalled)'
        return f'{topic}: messages lost before {me} could take them (raise the depth)'

    def status(self) -> AlarmStatus:
        """Diagnostics: WARN with each endpoint's problem and fix while events were counted."""
        values, problems = {}, []
        for (kind, topic), e in sorted(self._endpoints.items()):
            values.update((f'{kind} {topic} {event}', str(n))
                          for event, n in e.counts.items() if n)
            if any(e.counts.values()):
                problems.append(e)
        if not problems:
            return AlarmStatus('qos', OK, 'no QoS events', values)
        return AlarmStatus('qos', WARN, '; '.join(self._advice(e) for e in problems), values)
