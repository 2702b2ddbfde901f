"""
The replay's forked helper processes: whether this platform forks; dying with the parent.

The order process (:mod:`~rotor_monitor.offline.order_replay`), the .rrd
writer (:mod:`~rotor_monitor.offline.dashboard_process`) and the report's
second drawer (:mod:`~rotor_monitor.offline.report_processes`) are forked
children of the replay.
"""
import ctypes
import multiprocessing
import os
import signal


def can_fork() -> bool:
    """Return whether this platform can fork the replay's helper processes."""
    return 'fork' in multiprocessing.get_all_start_methods()


def end_with_parent(parent_pid: int) -> None:
    """Have the kernel SIGTERM this process when its parent dies (Linux; elsewhere nothing)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG: no orphan blocked on a pipe write
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)
