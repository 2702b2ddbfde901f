"""
The ingest loop without ROS: source -> block assembler -> publish callbacks.

:class:`IngestPump` owns the source. Bus errors (``can.CanError``,
``OSError``) close it and reopen it with exponential back-off; a damaged
replay file ends the replay with the error kept for diagnostics; bad
traffic is counted by the assembler. Nothing in here raises to the caller
while running, so a node built on it never dies on bad data.
"""
from collections.abc import Callable
from dataclasses import dataclass
import threading
import time
from typing import Optional

import can
from rotor_monitor.ingest.block_assembler import BlockAssembler, IngestCounters
from rotor_monitor.ingest.can_codec import FRAME_FAULTS
from rotor_monitor.ingest.sources import Source, SourceError
from rotor_monitor.records import SpeedSample, VibrationBlock

RUNNING = 'running'
RECONNECTING = 'reconnecting'
FINISHED = 'finished'
FAILED = 'failed'


def nothing_used(source: Source, assembler: BlockAssembler) -> str:
    """
    Return the one line for a replay that gave no record: what it held, what the DBC maps.

    ``source`` the finished Source (its :meth:`contents`), ``assembler`` the
    BlockAssembler whose counters say how its frames were dropped.
    """
    counters = assembler.counters
    if not counters.frames:
        return f'{source.contents()}; not one speed sample or vibration block in it'
    dropped = ', '.join(f'{kind} {getattr(counters, kind)}' for kind in FRAME_FAULTS
                        if getattr(counters, kind)) or 'too few frames for one block'
    mapped = ', '.join(f'{name} {frame_id}' for name, frame_id in assembler.codec.mapped_ids)
    return (f'{source.contents()}; not one frame of the DBC gave data ({dropped}); the '
            f'channel map reads {mapped}')


@dataclass(frozen=True)
class Backoff:
    """Reconnect delays: ``first_s`` doubling up to ``max_s`` (seconds)."""

    first_s: float = 0.5
    max_s: float = 10.0

    def delay(self, attempt: int) -> float:
        """Return the wait (s) before reconnect ``attempt`` (1, 2, ...)."""
        return min(self.max_s, self.first_s * 2.0 ** max(0, attempt - 1))


class IngestPump:
    """
    Pull items from a source, assemble them and hand the records on.

    ``open_source`` callable returning a new Source; ``assembler`` a
    BlockAssembler; ``on_speed`` / ``on_vibration`` called with each
    SpeedSample / VibrationBlock; ``on_time`` (optional) with the source's
    recorded time in ns (for /clock); ``on_speeds`` (optional) with runs of
    consecutive decoded SpeedSamples and their recorded times
    (``on_speeds(times_ns, samples)`` instead of on_time and on_speed for
    each); ``log`` (optional) with one-line messages. ``state`` is RUNNING,
    RECONNECTING, FINISHED or FAILED and ``error`` the last problem in words.
    """

    def __init__(self, open_source: Callable[[], Source], assembler: BlockAssembler,
                 on_speed: Callable[[SpeedSample], object],
                 on_vibration: Callable[[VibrationBlock], object],
                 on_time: Optional[Callable[[int], object]] = None,
                 log: Optional[Callable[[str], object]] = None,
                 backoff: Backoff = Backoff(),
                 on_speeds: Optional[Callable[[list[int], list[SpeedSample]], object]] = None
                 ) -> None:
        self.open_source = open_source
        self.assembler = assembler
        self.on_speed = on_speed
        self.on_vibration = on_vibration
        self.on_time = on_time
        self.on_speeds = on_speeds
        # The run of SpeedSamples (and their recorded times) not yet handed to on_speeds.
        self._run_times: list[int] = []
        self._run: list[SpeedSample] = []
        self.log = log or (lambda text: None)
        self.backoff = backoff
        self.state = RECONNECTING
        self.error = ''
        self.last_item_wall: Optional[float] = None
        self.source: Optional[Source] = None
        self._attempt = 0
        self._retry_at = 0.0
        self.records = 0
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    @property
    def counters(self) -> IngestCounters:
        """Return the assembler's IngestCounters."""
        return self.assembler.counters

    def step(self, timeout: float = 0.1, batch: int = 256) -> bool:
        """
        Handle up to ``batch`` items, waiting at most ``timeout`` s for the first.

        Return False once the pump has nothing more to do (replay finished or failed).
        """
        if self.state in (FINISHED, FAILED):
            return False
        source = self.source if self.source is not None else self._connect(timeout)
        if source is None:
            return self.state not in (FINISHED, FAILED)
        speeds = self.on_speeds
        try:
            for i in range(batch):
                try:
                    item = source.recv(timeout if i == 0 else 0.0)
                except BaseException:
                    self._hand_run()  # what came before, as if handed on one by one
                    raise
                if item is None:
                    break
                if speeds is not None and type(item) is SpeedSample:
                    self._run_times.append(source.time_ns)
                    self._run.append(item)
                    continue
                self._hand_run()
                self._handle(item)
            self._hand_run()
            if source.finished:
                self._end_of_replay()
        except SourceError as err:
            self._finish(FAILED, str(err))
        except (can.CanError, OSError) as err:
            text = str(err)
            if source.replay:  # a recording does not come back by reconnecting
                self._finish(FAILED, f'replay stopped: {source.name}: {text}')
                return False
            self.assembler.note_bus_error(bus_off='bus off' in text.lower()
                                          or 'bus-off' in text.lower())
            self._drop_source(f'bus error on {source.name}: {text}')
        except Exception as err:  # noqa: B902 - a third-party reader or decoder: never die
            text = f'{source.name}: {type(err).__name__}: {str(err)[:300]}'
            if source.replay:
                self._finish(FAILED, f'replay stopped: {text}')
            else:
                self._drop_source(f'unexpected error on {text}')
        return self.state not in (FINISHED, FAILED)

    def _hand_run(self) -> None:
        """Hand the run of SpeedSamples collected to on_speeds (emptied first)."""
        run = self._run
        if run and self.on_speeds is not None:
            times = self._run_times
            self._run, self._run_times = [], []
            self.last_item_wall = time.monotonic()
            self.assembler.counters.speed_samples += len(run)
            self.records += len(run)
            self.on_speeds(times, run)

    def _handle(self, item):
        self.last_item_wall = time.monotonic()
        if self.on_time is not None:
            self.on_time(self.source.time_ns)
        # A decoded record goes straight on (a 100 Hz tach: no list, no second dispatch).
        if type(item) is SpeedSample:
            self.assembler.counters.speed_samples += 1
            self.records += 1
            self.on_speed(item)
        elif isinstance(item, can.Message):
            self._publish(self.assembler.feed(item))
        else:
            counters = self.assembler.counters
            if isinstance(item, VibrationBlock):
                counters.blocks += 1
            else:
                counters.speed_samples += 1
            self._publish([item])

    def _publish(self, records):
        for record in records:
            self.records += 1
            if isinstance(record, SpeedSample):
                self.on_speed(record)
            else:
                self.on_vibration(record)

    def _end_of_replay(self):
        """Finish a replay: FAILED with one line if it gave no record at all."""
        self._publish(self.assembler.flush())
        if self.records:
            self._finish(FINISHED, f'replay of {self.source.name} finished')
        else:
            self._finish(FAILED, nothing_used(self.source, self.assembler))

    def _connect(self, timeout: float) -> Optional[Source]:
        """Open the source unless waiting to retry; return it, or None if not open."""
        now = time.monotonic()
        if now < self._retry_at:
            time.sleep(min(timeout, self._retry_at - now))
            return None
        try:
            source = self.open_source()
        except SourceError as err:
            self._finish(FAILED, str(err))
            return None
        except (can.CanError, OSError, ValueError) as err:
            self._attempt += 1
            self._retry_at = now + self.backoff.delay(self._attempt)
            self.error = f'cannot open the source: {err}; retry in ' \
                f'{self._retry_at - now:.1f} s'
            self.log(self.error)
            return None
        except Exception as err:  # noqa: B902 - a source that cannot be opened at all
            self._finish(FAILED, f'cannot open the source: {type(err).__name__}: '
                                 f'{str(err)[:300]}')
            return None
        self.source = source
        if self._attempt:
            self.assembler.counters.reconnects += 1
            self.log(f'reconnected to {source.name}')
        self._attempt = 0
        self.state = RUNNING
        self.error = ''
        return source

    def _drop_source(self, text):
        self._close()
        self._attempt += 1
        self._retry_at = time.monotonic() + self.backoff.delay(self._attempt)
        self.state = RECONNECTING
        self.error = text
        self.log(f'{text}; reconnecting in {self._retry_at - time.monotonic():.1f} s')

    def _finish(self, state, text):
        self._publish(self.assembler.flush())
        self._close()
        self.state = state
        self.error = text if state == FAILED else ''
        self.log(text)

    def _close(self):
        if self.source is not None:
            try:
                self.source.shutdown()
            except (can.CanError, OSError):
                pass
            self.source = None

    def run(self) -> None:
        """Step until stopped or done (the body of the ingest thread)."""
        while not self._stop.is_set() and self.step():
            pass

    def start(self) -> None:
        """Run in a daemon thread."""
        self._thread = thread = threading.Thread(target=self.run, name='ingest', daemon=True)
        thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and close the source."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        self._close()

    @property
    def done(self) -> bool:
        """Return whether a replay has finished or failed."""
        return self.state in (FINISHED, FAILED)


def probe_recording(pump: IngestPump) -> None:
    """
    Step a replay ``pump`` until its first record, then close it.

    Raises SourceError with the pump's one-line reason when the recording
    gives no record at all (nothing wanted, nothing decodable, damaged
    before the first record). The pump's callbacks are replaced: nothing
    is published.
    """
    found = []
    pump.on_speed = pump.on_vibration = found.append
    pump.on_time = pump.on_speeds = None
    while not found and pump.step(timeout=0.0, batch=64):
        pass
    pump.stop()
    if not found and pump.state == FAILED:
        raise SourceError(pump.error)
