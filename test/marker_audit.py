"""
A pytest plugin that lists the tests too long for ``make test-fast``: the honest-marker audit.

Load it by name with test/ on the path; run the quick set serially, because it reports
per-test cost::

    PYTHONPATH=test .venv/bin/python -m pytest -p marker_audit -p no:cacheprovider \
        -m "not slow and not ros" test --marker-audit-limit 1.0

Each test is charged the CPU time of this process (every thread) and of the child
processes it waited for, plus the wall time it spent not computing (sleeps, waits on
sockets or on a child), from its setup to its teardown, so a module fixture is charged
to the first test that uses it. CPU time does not grow with machine load the way wall
time does; the waiting part does, when the machine is busy, so audit on a quiet machine
(``uptime`` load below the core count). The report lists every test over the limit that
carries neither ``slow`` nor ``ros``, and the totals of the run. It reports; it does not
fail the run.
"""
from dataclasses import dataclass
import os
import resource
import time

import pytest


@dataclass
class Cost:
    """What one test cost from setup to teardown (s)."""

    nodeid: str
    cpu_s: float
    wall_s: float
    marked: bool

    @property
    def waiting_s(self) -> float:
        """Wall time not spent computing here or in a reaped child (s, >= 0)."""
        return max(self.wall_s - self.cpu_s, 0.0)


def _cpu_s() -> float:
    """CPU time (user + system, s) of this process and of its reaped children."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def pytest_addoption(parser: pytest.Parser) -> None:
    """Add ``--marker-audit-limit`` (s): the cost above which a test must be slow or ros."""
    parser.addoption('--marker-audit-limit', type=float, default=1.0, metavar='SECONDS',
                     help='list unmarked tests whose CPU or waiting time exceeds SECONDS')


COSTS: list[Cost] = []


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    """Charge ``item`` the CPU and wall time of its setup, call and teardown."""
    cpu, wall = _cpu_s(), time.perf_counter()
    yield
    marked = any(item.iter_markers('slow')) or any(item.iter_markers('ros'))
    COSTS.append(Cost(item.nodeid, _cpu_s() - cpu, time.perf_counter() - wall, marked))


def pytest_terminal_summary(terminalreporter, config: pytest.Config) -> None:
    """Print the unmarked tests over the limit (costliest first) and the run's totals."""
    if not COSTS:
        return
    limit = config.getoption('marker_audit_limit')
    over = sorted((c for c in COSTS if not c.marked and max(c.cpu_s, c.waiting_s) > limit),
                  key=lambda c: -max(c.cpu_s, c.waiting_s))
    write = terminalreporter.write_line
    terminalreporter.section(f'marker audit: unmarked tests over {limit:g} s')
    for cost in over:
        write(f'{cost.cpu_s:7.2f} s cpu {cost.waiting_s:7.2f} s waiting  {cost.nodeid}')
    cpu = sum(c.cpu_s for c in COSTS)
    waiting = sum(c.waiting_s for c in COSTS)
    write(f'{len(over)} of {len(COSTS)} tests over the limit; all tests: {cpu:.1f} s cpu, '
          f'{waiting:.1f} s waiting; load average now {os.getloadavg()[0]:.2f}')
