"""
Pacing and staleness agree: a late sender is not reported STALE, a stopped one is.

``send_frames`` runs on a fake clock (no timing of the machine): a bus whose
``send`` takes twice the frame period is a sender that falls behind; each
sent stamp goes through the SensorHealthMonitor with the node's 0.1 s clock
ticks, and the AlarmBoard counts the STALE periods an operator would see.
"""
import can
import numpy as np
import pytest
from rotor_monitor.alarms import SensorHealthConfig, SensorHealthMonitor
from rotor_monitor.alarms.console import AlarmBoard
from rotor_monitor.commands import simulate as simulate_cmd
from rotor_monitor.records import SpeedSample

NS = 1_000_000_000
PERIOD_S = 0.01  # a 100 Hz tach
STALE_S = 3.0


class FakeClock:
    """Stand-in for the ``time`` module: ``sleep`` and ``advance`` move it, ticking each 0.1 s."""

    def __init__(self):
        """Start at 2026-01-01 (wall) with no tick callback."""
        self.now_s = 0.0
        self.next_tick_s = 0.1
        self.on_tick = None

    def monotonic(self):
        """Return the monotonic time (s)."""
        return self.now_s

    def time(self):
        """Return the wall clock (s since 1970)."""
        return 1_767_225_600.0 + self.now_s

    def advance(self, seconds):
        """Move on ``seconds``, running the clock ticks that fall inside."""
        end = self.now_s + seconds
        while self.next_tick_s <= end:
            self.now_s = self.next_tick_s
            self.next_tick_s += 0.1
            if self.on_tick is not None:
                self.on_tick(self.time())
        self.now_s = end

    sleep = advance


class WatchedBus:
    """A bus on the fake clock: ``send`` takes ``cost_s`` and feeds the health monitor."""

    def __init__(self, clock, cost_s, stall_at=None, stall_s=0.0):
        """Cost ``cost_s`` per frame; frame number ``stall_at`` blocks ``stall_s`` more."""
        self.clock, self.cost_s = clock, cost_s
        self.stall_at, self.stall_s = stall_at, stall_s
        self.health = SensorHealthMonitor(SensorHealthConfig(stale_timeout_s=STALE_S))
        self.board = AlarmBoard()
        self.lags = []
        self.clock.on_tick = self.tick

    def tick(self, now_s):
        """Run the node's clock tick at ``now_s`` (wall, s)."""
        self.health.tick(int(now_s * NS))
        self.board.on_alarms(int(now_s * NS), [self.health.speed_status()])

    def send(self, msg):
        """Take the frame (after its cost), as the monitor would receive it."""
        cost = self.cost_s + (self.stall_s if len(self.lags) == self.stall_at else 0.0)
        self.clock.advance(cost)
        stamp_ns = int(round(msg.timestamp * NS))
        self.lags.append(self.clock.time() - msg.timestamp)
        self.health.check_speed(SpeedSample(stamp_ns, ('shaft',), np.array([100.0])), 0)
        self.board.on_alarms(int(self.clock.time() * NS), [self.health.speed_status()])


def send(monkeypatch, bus, frames, **kwargs):
    """Send ``frames`` with ``send_frames`` on the fake clock; return the Pacing."""
    monkeypatch.setattr(simulate_cmd, 'time', bus.clock)
    pacing = simulate_cmd.Pacing()
    assert simulate_cmd.send_frames(bus, frames, 1.0, pacing=pacing, **kwargs) == len(frames)
    bus.board.finish(int(bus.clock.time() * NS))
    return pacing


def tach(n):
    """Return ``n`` frames 10 ms apart (10 s for 1000)."""
    return [can.Message(timestamp=i * PERIOD_S, arbitration_id=0x100, data=bytes(8))
            for i in range(n)]


def test_a_sender_at_half_speed_is_late_not_stale(monkeypatch):
    """Every frame costs two periods: the sender moves the run on and nothing turns STALE."""
    bus = WatchedBus(FakeClock(), 2 * PERIOD_S)
    pacing = send(monkeypatch, bus, tach(1000), max_lag_s=1.0)
    assert max(bus.lags) <= 1.0 + 2 * PERIOD_S + 1e-5  # (float seconds since 1970)
    # 20 s of sending for a 10 s run: the 10 s lag is moved on in steps of about 1 s.
    assert 8 <= pacing.skips <= 10
    assert pacing.skipped_s + bus.lags[-1] == pytest.approx(10.0, abs=0.05)
    assert pacing.longest_skip_s == pytest.approx(1.0, abs=0.05)
    assert pacing.max_lag_s <= 1.0 and 'fell behind' in pacing.text()
    assert bus.board.stale_summary() == []


def test_without_the_bound_the_same_sender_reads_stale_while_data_flows(monkeypatch):
    """The old pacing (catch up, never move on): the data ages past the timeout: STALE."""
    bus = WatchedBus(FakeClock(), 2 * PERIOD_S)
    send(monkeypatch, bus, tach(1000))
    assert max(bus.lags) == pytest.approx(10.0, abs=0.05)
    assert bus.board.stale['sensor_health/speed'].total_s > 5.0


def test_a_sender_that_stops_is_stale_for_the_time_beyond_the_timeout(monkeypatch):
    """A 5 s stall on time otherwise: one STALE period of 5 - 3 = 2 s (to a clock tick)."""
    bus = WatchedBus(FakeClock(), PERIOD_S / 2, stall_at=300, stall_s=5.0)
    pacing = send(monkeypatch, bus, tach(1000), max_lag_s=1.0)
    assert pacing.skips == 1 and pacing.skipped_s == pytest.approx(5.0, abs=0.02)
    periods = bus.board.stale['sensor_health/speed']
    assert periods.count == 1
    assert periods.longest_s == pytest.approx(5.0 - STALE_S, abs=0.11)
    assert bus.board.stale_summary()[0].startswith('sensor_health/speed: STALE 1 time, 2.')
