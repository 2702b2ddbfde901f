"""
Node health on ``/diagnostics``: a small stand-in for diagnostic_updater.

diagnostic_updater has no Python wheel, so this publishes the same
diagnostic_msgs/DiagnosticArray (status ``name`` '<node>: <task>',
``hardware_id`` the rig) once per period and on demand. Each task is a
callable returning an AlarmStatus; a task that raises is reported as ERROR
with the exception text instead of stopping the node.
"""
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from rotor_monitor.messages import encode_alarms, TOPIC_DIAGNOSTICS
from rotor_monitor.records import AlarmStatus, ERROR, OK, WARN


@dataclass
class TopicCounter:
    """Messages received and rejected on one topic, with the last rejection reason."""

    topic: str
    received: int = 0
    malformed: int = 0
    last_error: str = ''

    def reject(self, error):
        """Count one message that could not be used, remembering why."""
        self.malformed += 1
        self.last_error = str(error)

    def status(self):
        """Return an AlarmStatus: WARN while some messages were rejected, else OK."""
        level = WARN if self.malformed else OK
        message = f'{self.malformed} rejected: {self.last_error}' if self.malformed else 'ok'
        return AlarmStatus(f'topic {self.topic}', level, message, {
            'received': str(self.received), 'malformed': str(self.malformed)})


class Updater:
    """Publish the statuses of registered tasks on /diagnostics every ``period_s``."""

    def __init__(self, node, period_s=1.0, hardware_id=''):
        """Create the publisher and timer on ``node``."""
        self._node = node
        self._tasks = []
        self.hardware_id = hardware_id
        self._pub = node.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, 10)
        self._timer = node.create_timer(float(period_s), self.update)

    def add(self, name, task):
        """Register ``task() -> AlarmStatus`` under ``name``."""
        self._tasks.append((name, task))

    def update(self):
        """Run every task and publish one DiagnosticArray."""
        statuses = []
        for name, task in self._tasks:
            try:
                status = task()
            except Exception as exc:  # noqa: B902 - a broken task is reported, never fatal
                status = AlarmStatus(name, ERROR, f'diagnostic task failed: {exc!r}')
            status.source = f'{self._node.get_name()}: {name}'
            statuses.append(status)
        now_ns = self._node.get_clock().now().nanoseconds
        self._pub.publish(encode_alarms(statuses, now_ns, self.hardware_id))
