"""
The report's figures drawn as PNGs in two processes: a forked child draws part of them.

The figures of a report are independent of each other and cost seconds of
matplotlib per replay whatever the bag length, on one core while the other
is idle. :func:`figure_pngs` forks one child (Linux), which draws its share
of the figures (:data:`FIGURE_COST` balances the shares) and sends their PNGs
back through a pipe while this process draws the rest. Both run the same
code on the same ReplayResult (the child is a copy of this process), so the
PNGs are byte for byte those of one process. A child that fails, or is
killed, costs only time: its figures are drawn here, with a warning. An
interrupted parent (Ctrl-C, SIGTERM) kills its child before it raises.
"""
from collections.abc import Callable
import logging
import os
import pickle
import signal
import traceback
from typing import Optional, TYPE_CHECKING

from rotor_monitor.offline.forking import can_fork, end_with_parent

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from rotor_monitor.offline.result import ReplayResult

log = logging.getLogger(__name__)

# Relative drawing cost of each figure (CPU measured on the 10-minute bench bag); a key not
# listed (a Bode plot per order) costs BODE_COST.
FIGURE_COST = {'speed': 2.2, 'campbell': 1.2, 'cascade': 3.4, 'polar': 1.3, 'order_map': 3.4}
BODE_COST = 1.1

# A figure function: the report's figure of ``key`` (None: no data), final.
Draw = Callable[['ReplayResult', str], Optional['Figure']]
# A figure's PNG: base64 text, None without data.
Png = Optional[str]


def split_keys(keys: list[str]) -> tuple[list[str], list[str]]:
    """
    Return (this process's keys, the child's keys): ``keys`` cut into two shares of equal cost.

    Greedy by cost (the dearest figure first, to the cheaper share); each
    share keeps the page order.
    """
    cost = {key: FIGURE_COST.get(key, BODE_COST) for key in keys}
    shares: tuple[list[str], list[str]] = ([], [])
    totals = [0.0, 0.0]
    for key in sorted(keys, key=lambda k: -cost[k]):
        side = 0 if totals[0] <= totals[1] else 1
        shares[side].append(key)
        totals[side] += cost[key]
    return sorted(shares[0], key=keys.index), sorted(shares[1], key=keys.index)


def _draw_pngs(result: 'ReplayResult', keys: list[str], draw: Draw,
               png: Callable[['Figure'], str]) -> dict[str, Png]:
    """Return the PNG of each of ``keys`` drawn here."""
    out: dict[str, Png] = {}
    for key in keys:
        fig = draw(result, key)
        out[key] = None if fig is None else png(fig)
    return out


def _child(write_fd: int, parent_pid: int, result: 'ReplayResult', keys: list[str],
           draw: Draw, png: Callable[['Figure'], str]) -> None:
    """In the forked child: draw ``keys``, send their PNGs, exit (never returns)."""
    code = 1
    try:
        end_with_parent(parent_pid)
        # The parent's handlers (SIGTERM -> KeyboardInterrupt) are not the child's: the
        # parent kills it when it stops.
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        payload = pickle.dumps(_draw_pngs(result, keys, draw, png),
                               protocol=pickle.HIGHEST_PROTOCOL)
        with os.fdopen(write_fd, 'wb') as stream:
            stream.write(payload)
        code = 0
    except BaseException:  # noqa: B902 - whatever broke, the parent draws these figures
        traceback.print_exc()
    finally:
        os._exit(code)


def _received(payload: bytes, status: int) -> Optional[dict[str, Png]]:
    """Return the child's PNGs by key from its ``payload`` and wait status; None if it failed."""
    if os.waitstatus_to_exitcode(status) != 0 or not payload:
        return None
    try:
        return pickle.loads(payload)
    except (pickle.UnpicklingError, EOFError, ValueError):
        return None


def figure_pngs(result: 'ReplayResult', keys: list[str], draw: Draw,
                png: Callable[['Figure'], str], parallel: bool = False) -> dict[str, Png]:
    """
    Return the PNG (base64) of every figure of ``keys``, in their order (None: no data).

    ``draw(result, key)`` draws one figure and ``png(figure)`` encodes it.
    With ``parallel`` (where this platform forks) a child process draws
    about half of them (:func:`split_keys`); the PNGs are the same.
    """
    if not parallel or len(keys) < 2 or not can_fork():
        return _draw_pngs(result, keys, draw, png)
    mine, theirs = split_keys(keys)
    read_fd, write_fd = os.pipe()
    parent_pid = os.getpid()
    try:
        pid = os.fork()
    except OSError as err:  # no process to be had (limits): all here, same PNGs
        os.close(read_fd)
        os.close(write_fd)
        log.info('report figures drawn in one process: %s', err)
        return _draw_pngs(result, keys, draw, png)
    if pid == 0:
        os.close(read_fd)
        _child(write_fd, parent_pid, result, theirs, draw, png)
    os.close(write_fd)
    with os.fdopen(read_fd, 'rb') as stream:
        try:
            pngs = _draw_pngs(result, mine, draw, png)
            payload = stream.read()
            status = os.waitpid(pid, 0)[1]
            pid = 0
        finally:
            if pid:  # interrupted before the child was reaped: it must not outlive the report
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
    received = _received(payload, status)
    if received is None or set(received) != set(theirs):
        log.warning('report figures %s: the second process failed; drawing them here',
                    ', '.join(theirs))
        received = _draw_pngs(result, theirs, draw, png)
    pngs.update(received)
    return {key: pngs[key] for key in keys}
