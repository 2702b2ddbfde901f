"""
Report figures drawn in two processes: the files of one, and a failed child costs only time.

The mechanics run on stand-in figures (a key becomes its "PNG"); one test
writes a real replay's report both ways and compares the bytes.
"""
import logging
import os
import signal
import time

from helpers import records, write_bag
from helpers import REPLAY_CONFIG as CONFIG
from helpers import REPLAY_FS as FS
from helpers import REPLAY_SETTINGS as SETTINGS
import pytest
from rotor_monitor.offline import report, report_processes
from rotor_monitor.offline.replay import replay, ReplaySettings
from rotor_monitor.offline.report_processes import FIGURE_COST, figure_pngs, split_keys
from rotor_monitor.sim.simulator import RigSimulator

KEYS = ['speed', 'campbell', 'cascade', '0.5x', '1x', '2x', 'polar', 'order_map']
PARENT = os.getpid()


def stand_in(result, key):
    """Draw the stand-in figure of ``key`` (None for 'polar': no data)."""
    return None if key == 'polar' else f'figure {key}'


def encode(fig):
    """Encode a stand-in figure."""
    return f'png of {fig}'


def test_split_keys_balances_the_cost_and_keeps_the_page_order():
    mine, theirs = split_keys(KEYS)
    assert sorted(mine + theirs) == sorted(KEYS)
    assert mine == [k for k in KEYS if k in mine] and theirs == [k for k in KEYS if k in theirs]
    cost = [sum(FIGURE_COST.get(k, report_processes.BODE_COST) for k in share)
            for share in (mine, theirs)]
    assert abs(cost[0] - cost[1]) <= max(FIGURE_COST.values())
    assert split_keys(['speed']) == (['speed'], [])


def test_two_processes_give_the_pngs_of_one_in_page_order():
    one = figure_pngs(None, KEYS, stand_in, encode, parallel=False)
    two = figure_pngs(None, KEYS, stand_in, encode, parallel=True)
    assert list(two) == KEYS
    assert two == one
    assert two['polar'] is None and two['1x'] == 'png of figure 1x'


def child_fails(result, key):
    """Raise in the forked child only."""
    if os.getpid() != PARENT:
        raise RuntimeError('broken in the child')
    return stand_in(result, key)


def child_killed(result, key):
    """Kill the forked child (as the OOM killer would)."""
    if os.getpid() != PARENT:
        os.kill(os.getpid(), signal.SIGKILL)
    return stand_in(result, key)


@pytest.mark.parametrize('draw', [child_fails, child_killed], ids=['fails', 'killed'])
def test_a_failed_child_costs_only_time(draw, caplog):
    caplog.set_level(logging.WARNING, logger='rotor_monitor.offline.report_processes')
    pngs = figure_pngs(None, KEYS, draw, encode, parallel=True)
    assert pngs == figure_pngs(None, KEYS, stand_in, encode, parallel=False)
    assert any('second process failed' in r.getMessage() for r in caplog.records)


def test_an_interrupted_report_leaves_no_child_behind(monkeypatch):
    forked = []
    real_fork = os.fork

    def fork():
        pid = real_fork()
        if pid:
            forked.append(pid)
        return pid

    def draw(result, key):
        if os.getpid() != PARENT:
            time.sleep(60)  # the child is still drawing when the parent is interrupted
        raise KeyboardInterrupt

    monkeypatch.setattr(report_processes.os, 'fork', fork)
    with pytest.raises(KeyboardInterrupt):
        figure_pngs(None, KEYS, draw, encode, parallel=True)
    assert len(forked) == 1
    with pytest.raises(ChildProcessError):  # killed and reaped: nothing left to wait for
        os.waitpid(forked[0], os.WNOHANG)


def test_a_report_drawn_in_two_processes_is_the_report_of_one(tmp_path):
    simulator = RigSimulator(CONFIG, sample_rate_hz=FS, seed=3)
    bag = write_bag(tmp_path / 'bag', records(simulator.synthesize('runup:500:3300:12s')),
                    'sqlite3')
    result = replay(bag, CONFIG, ReplaySettings(comparator=SETTINGS.comparator, progress=False))
    files = {}
    for parallel in (False, True):
        out = tmp_path / f'report_{parallel}'
        report.write_report(result, out, parallel=parallel)
        files[parallel] = [(out / name).read_bytes() for name in ('report.html', 'summary.json')]
    assert files[True] == files[False]
    assert files[True][0].count(b'data:image/png;base64,') == sum(
        fig is not None for fig in report.draw_figures(result).values())
