"""First-out indication: which alarm source alarmed first since every source was OK."""
from collections.abc import Iterable

from rotor_monitor.records import AlarmStatus, ERROR, WARN


class FirstOut:
    """
    First-out indication across alarm sources.

    The first source to reach WARN (alert) and the first to reach ERROR
    (danger) since every source was last OK are remembered until all are
    OK again. STALE does not count as an alarm here.
    """

    def __init__(self) -> None:
        """Start with no first-out."""
        self.alert: str | None = None
        self.danger: str | None = None

    def update(self, statuses: Iterable[AlarmStatus]) -> None:
        """Update from the current AlarmStatus list (in priority order)."""
        self.update_levels([(s.source, s.level) for s in statuses])

    def update_levels(self, levels: Iterable[tuple[str, int]]) -> None:
        """Update from the current (source, level) pairs (in priority order)."""
        active = [(source, level) for source, level in levels if level in (WARN, ERROR)]
        if not active:
            self.alert = self.danger = None
            return
        if self.alert is None:
            self.alert = active[0][0]
        if self.danger is None:
            self.danger = next((source for source, level in active if level == ERROR), None)

    def mark(self, statuses: list[AlarmStatus]) -> list[AlarmStatus]:
        """Add a 'first_out' value ('alert'/'danger'/'alert,danger') to the first-out statuses."""
        for s in statuses:
            tags = [t for t, src in (('alert', self.alert), ('danger', self.danger))
                    if src == s.source]
            if tags:
                s.values['first_out'] = ','.join(tags)
        return statuses
