"""
API 670-style alert/danger alarm on one scalar: setpoints, hysteresis, on/off delays.

Time is message time in integer ns (never the wall clock), so a replay reproduces the
live history. Levels are :class:`rotor_monitor.records.AlarmLevel` (alert = WARN,
danger = ERROR).
"""
from dataclasses import dataclass, field
import math

from rotor_model.errors import ConfigError
from rotor_model.units import NS
from rotor_monitor.records import AlarmLevel, ERROR, OK, WARN


@dataclass(frozen=True)
class SetpointConfig:
    """
    Alert/danger setpoints in the units of the watched value.

    ``hysteresis`` fraction of a setpoint the value must fall below it to
    clear; ``on_delay_s`` time the value must stay above a setpoint before it
    alarms; ``off_delay_s`` time below (minus hysteresis) before it clears.
    Only the two setpoints may be given by position.
    """

    alert: float
    danger: float
    hysteresis: float = field(default=0.05, kw_only=True)
    on_delay_s: float = field(default=1.0, kw_only=True)
    off_delay_s: float = field(default=2.0, kw_only=True)

    def __post_init__(self) -> None:
        """Reject inconsistent setpoints, naming the field."""
        if not self.alert <= self.danger:
            raise ConfigError(f'alert={self.alert} must be <= danger={self.danger}')
        if not 0.0 <= self.hysteresis < 1.0:
            raise ConfigError(f'hysteresis={self.hysteresis}, must be in [0, 1)')
        if self.on_delay_s < 0 or self.off_delay_s < 0:
            raise ConfigError(f'on_delay_s={self.on_delay_s}, off_delay_s={self.off_delay_s} '
                              'must be >= 0 s')


@dataclass
class _Threshold:
    """One latched setpoint: ``active`` since the last toggle, moving towards a toggle since."""

    active: bool = False
    since_ns: int | None = None

    def update(self, above: bool, below: bool, stamp_ns: int, on_ns: int, off_ns: int) -> None:
        """Advance with ``above`` (>= setpoint) / ``below`` (< setpoint - hysteresis)."""
        moving = below if self.active else above
        if not moving:
            self.since_ns = None
            return
        if self.since_ns is None:
            self.since_ns = stamp_ns
        if stamp_ns - self.since_ns >= (off_ns if self.active else on_ns):
            self.active = not self.active
            self.since_ns = None


class AlertDangerAlarm:
    """
    API 670-style two-level alarm on one scalar.

    Alert and danger are separate latched thresholds, each with its own on
    and off delay timer, so a value that jumps straight to danger raises
    both after ``on_delay_s``. NaN values leave the state unchanged.
    """

    def __init__(self, config: SetpointConfig) -> None:
        """Start OK with the given SetpointConfig."""
        self.config = config
        self._alert = _Threshold()
        self._danger = _Threshold()
        self._on_ns = int(config.on_delay_s * NS)
        self._off_ns = int(config.off_delay_s * NS)

    @property
    def level(self) -> AlarmLevel:
        """OK, WARN (alert) or ERROR (danger)."""
        return ERROR if self._danger.active else WARN if self._alert.active else OK

    def update(self, value: float, stamp_ns: int, multiplier: float = 1.0) -> AlarmLevel:
        """Feed ``value`` at ``stamp_ns`` with setpoints scaled by ``multiplier``; return level."""
        if not math.isfinite(value):
            return self.level
        c = self.config
        for threshold, setpoint in ((self._alert, c.alert), (self._danger, c.danger)):
            setpoint *= multiplier
            threshold.update(value >= setpoint, value < setpoint * (1.0 - c.hysteresis),
                             stamp_ns, self._on_ns, self._off_ns)
        return self.level
