"""
The replay's .rrd written by a forked process: Rerun off the replay's critical path.

:class:`DashboardProcess` stands in for a
:class:`~rotor_monitor.views.rerun_view.RerunView` logging in the caller's
thread (``log_now``, ``close``, ``dropped``): ``import rerun`` (about 0.6 s
of CPU), building the Arrow columns and Rerun's encoding threads run in a
child process, fed the records through a pipe, BATCH_RECORDS to one send.
The child logs them in the order given with the same RerunView, so the
.rrd holds what one process would have written. This process keeps only
the pickling of what the view logs (:mod:`rotor_monitor.views.dashboard_feed`:
decimated signals, the last frames of an output).

:func:`open_dashboard` forks it where the platform can, and falls back to a
view in this process otherwise.
"""
import multiprocessing
import os
import signal
import sys
from typing import Any, Protocol

from rotor_model.errors import RotorModelError
from rotor_monitor.analysis.comparator import ComparatorOutput
from rotor_monitor.offline.forking import can_fork, end_with_parent
from rotor_monitor.records import Prediction
from rotor_monitor.views.dashboard_feed import MAX_FREQ_HZ, shown

# Records pickled in one pipe send: one send per record would cost more than the record.
BATCH_RECORDS = 64
# The signals that stop a replay (replay.py turns SIGTERM into Ctrl-C).
_STOP = {signal.SIGINT, signal.SIGTERM}


class DashboardView(Protocol):
    """What the replay asks of its dashboard: a RerunView logging in the caller's thread."""

    dropped: int

    def log_now(self, record: Any) -> None:
        """Log one record."""

    def close(self, timeout_s: float = 10.0) -> None:
        """Log what is pending and finish the .rrd."""


def _dashboard_worker(conn, path, prediction, options, parent_pid):
    """Child process: a RerunView writing ``path``, fed batches of records until None."""
    # Ctrl-C is the parent's to handle (it closes the pipe): no second traceback here.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP)  # held by the parent over the fork
    end_with_parent(parent_pid)
    try:
        view = _local_view(path, prediction, options)
        while (records := conn.recv()) is not None:
            for record in records:
                view.log_now(record)
        view.close(timeout_s=60.0)
        answer = ('ok', view.dropped)
    except EOFError:  # the parent stopped (interrupted) without closing the .rrd: nobody asks
        conn.close()
        return
    except RotorModelError as err:
        answer = ('error', str(err))
    except Exception as err:  # noqa: B902 - any failure goes back to the parent as text
        answer = ('error', f'{type(err).__name__}: {err}')
    try:
        conn.send(answer)
    except OSError:
        pass  # the parent is gone
    finally:
        conn.close()


def _local_view(path: str, prediction: Prediction, options: dict[str, Any]) -> DashboardView:
    """
    Return a RerunView saving ``path`` (``options`` its keywords), the prediction logged.

    Raises RotorModelError when the file cannot be written.
    """
    from rotor_monitor.views.rerun_view import RerunSinks, RerunView
    try:
        view = RerunView(RerunSinks(save_path=path), start=False, **options)
    except (OSError, RuntimeError) as err:  # rerun's FileSink: RuntimeError
        raise RotorModelError(f'rerun_path {path}: the .rrd cannot be written ({err}); '
                              'give a file path in a writable folder') from None
    view.log_now(prediction)
    return view


class DashboardProcess:
    """
    A RerunView saving ``path`` in a forked process (see the module docstring).

    Raises OSError when no process is to be had (limits); :meth:`close`
    raises RotorModelError when the process failed.
    """

    def __init__(self, path: str, prediction: Prediction, options: dict[str, Any]):
        """Start the child: a RerunView with keywords ``options``, ``prediction`` logged first."""
        self._max_freq_hz = float(options.get('max_freq_hz', MAX_FREQ_HZ))
        context = multiprocessing.get_context('fork')
        self._conn, child = context.Pipe()
        self._process = context.Process(
            target=_dashboard_worker, name='replay-dashboard',
            args=(child, path, prediction, options, os.getpid()), daemon=True)
        self._batch: list[Any] = []
        self._failed = False
        self.dropped = 0
        # A stop signal during the fork would land in the at-fork handlers (logging's),
        # where Python ignores the KeyboardInterrupt: held until the fork is done.
        held = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP)
        try:
            self._process.start()
        finally:
            child.close()
            signal.pthread_sigmask(signal.SIG_SETMASK, held)

    def log_now(self, record: Any) -> None:
        """Queue one record for the child; send the batch when full."""
        self._batch.append(shown(record, self._max_freq_hz)
                           if isinstance(record, ComparatorOutput) else record)
        if len(self._batch) >= BATCH_RECORDS:
            self._send()

    def _send(self, end: bool = False) -> None:
        """Send the batch (and the end, None) unless the child already failed."""
        batch, self._batch = self._batch, []
        if self._failed:
            return
        try:
            if batch:
                self._conn.send(batch)
            if end:
                self._conn.send(None)
        except OSError:  # the child ended: close() says why
            self._failed = True

    def close(self, timeout_s: float = 60.0) -> None:
        """Send what is pending, wait up to ``timeout_s`` for the child to finish the .rrd."""
        self._send(end=True)
        try:
            if not self._conn.poll(timeout_s):
                raise TimeoutError(f'no answer in {timeout_s:g} s')
            status, value = self._conn.recv()
        except Exception as err:  # noqa: B902 - killed mid-send: EOF, a short read, bad pickle
            status = 'error'
            value = f'it ended without finishing the .rrd ({type(err).__name__}: {err})'
        if self._process.is_alive() and status != 'ok':
            self._process.terminate()
        self._process.join()
        self._conn.close()
        if status != 'ok':
            raise RotorModelError(f'replay dashboard process failed: {value}')
        self.dropped = value


def check_rrd_path(path: str) -> None:
    """
    Raise RotorModelError unless a .rrd can be created at ``path`` (before any replay work).

    A folder, or a folder without write permission, is refused at once: found
    by the forked writer, it would only show once the whole recording had
    been replayed.
    """
    target = os.path.abspath(path)
    folder = os.path.dirname(target)
    why = 'it is a folder' if os.path.isdir(target) else \
        f'{folder} is not a writable folder' if not os.access(folder, os.W_OK | os.X_OK) else ''
    if why:
        raise RotorModelError(f'rerun_path {path}: the .rrd cannot be written ({why}); '
                              'give a file path in a writable folder')


def open_dashboard(path: str, prediction: Prediction, options: dict[str, Any],
                   parallel: bool) -> DashboardView:
    """
    Return a view saving the .rrd ``path``, ``prediction`` logged: forked when ``parallel``.

    ``options`` the RerunView keywords; a ``path`` where no .rrd can be
    written raises RotorModelError (:func:`check_rrd_path`). Where no process can be forked
    (platform, limits), or not ``parallel``, the view logs in this process:
    the same .rrd. So it does where Rerun is loaded already: its import
    starts threads, and a forked child has none of them (a Rust lock held
    by one would never be released).
    """
    check_rrd_path(path)
    if parallel and can_fork() and 'rerun_bindings' not in sys.modules:
        try:
            return DashboardProcess(path, prediction, options)
        except OSError:
            pass  # no process to be had: this one writes the same .rrd
    return _local_view(path, prediction, options)
