"""Campaign replay (local workers, Dask LocalCluster) into the catalog, and the trend page."""
import copy
import json
import os

from catalog_fixtures import *  # noqa: F401,F403 - the shared pytest fixtures
from catalog_fixtures import CONFIG, new_database
import pytest
from rotor_monitor.campaign import catalog
from rotor_monitor.campaign import runner as campaign
from rotor_monitor.campaign.trends import trends, write_trends

MOUNTS = 'bodies.engine_block.mounts.stiffness_scale'


def _check_outcomes(outcomes, bags, target):
    """Two good bags replayed with their report folders, the damaged one recorded as failed."""
    by_bag = {os.path.basename(o.bag): o for o in outcomes}
    assert {b: o.status for b, o in by_bag.items()} == {
        'run_0': 'ok', 'run_1': 'ok', 'damaged': 'failed'}
    assert by_bag['damaged'].error
    for name in ('run_0', 'run_1'):
        folder = by_bag[name].report_dir
        assert sorted(os.listdir(folder)) == ['report.html', 'summary.json']
        assert not os.path.exists(folder + '.partial')
        assert by_bag[name].data_s == pytest.approx(8.0, abs=0.1)
    with catalog.open_catalog(target) as cat:
        runs = {os.path.basename(r['bag_path']): r for r in cat.runs()}
        assert {b: r['status'] for b, r in runs.items()} == {
            'run_0': 'ok', 'run_1': 'ok', 'damaged': 'failed'}
        assert runs['damaged']['error'] == by_bag['damaged'].error
        assert runs['run_0']['report_dir'] == by_bag['run_0'].report_dir
        assert cat.counts()['critical_comparisons'] > 0
    return by_bag


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_local_campaign_records_failures_skips_and_forces(bags, tmp_path, capsys):
    """2 local workers: a damaged bag fails alone; a re-run skips; --force replays again."""
    from rotor_monitor.cli import main
    target = str(tmp_path / 'cat.sqlite')
    paths = bags['good'] + [bags['damaged']]
    argv = ['campaign', 'replay', *paths, '--config', CONFIG, '--catalog', target,
            '--out', str(tmp_path / 'reports'), '--workers', '2', '--no-rerun']
    assert main(argv) == 1
    out = capsys.readouterr()
    assert 'campaign: 3/3 bags (2 ok, 1 failed, 0 skipped)' in out.err
    assert 'h of data' in out.err and 'real time' in out.err and 'bags/min' in out.err
    assert f'failed: {bags["damaged"]}: ' in out.out
    with catalog.open_catalog(target) as cat:
        first = {r['bag_path']: r['written_at'] for r in cat.runs()}
    again = campaign.campaign_replay(paths, CONFIG, target, str(tmp_path / 'reports'),
                                     workers=2, rerun=False)
    assert [o.status for o in again] == ['skipped'] * 3
    forced = campaign.campaign_replay(bags['good'][:1], CONFIG, target,
                                      str(tmp_path / 'reports'), rerun=False, force=True)
    assert [o.status for o in forced] == ['ok']
    with catalog.open_catalog(target) as cat:
        runs = {r['bag_path']: r['written_at'] for r in cat.runs()}
    assert set(runs) == set(first) and len(runs) == 3
    assert runs[bags['good'][0]] > first[bags['good'][0]]
    assert runs[bags['good'][1]] == first[bags['good'][1]]


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_dask_local_cluster_campaign_into_postgresql(bags, postgres_server, tmp_path):
    """A Dask LocalCluster of 2 worker processes replays the campaign into PostgreSQL."""
    from distributed import LocalCluster
    target = new_database(postgres_server)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, host='127.0.0.1') as cluster:
        outcomes = campaign.campaign_replay(
            bags['good'] + [bags['damaged']], CONFIG, target, str(tmp_path / 'reports'),
            scheduler=cluster.scheduler_address, rerun=False)
    _check_outcomes(outcomes, bags, target)


def test_missing_bag_refused_before_any_replay(tmp_path, capsys):
    """A PATH that does not exist: exit 2, one line naming it, nothing written."""
    from rotor_monitor.cli import main
    rc = main(['campaign', 'replay', str(tmp_path / 'nope'), '--config', CONFIG,
               '--catalog', str(tmp_path / 'cat.sqlite')])
    assert rc == 2
    assert capsys.readouterr().err.strip() == (
        f'rotor-monitor campaign: error: bag {tmp_path / "nope"}: no such file or directory')
    assert not (tmp_path / 'cat.sqlite').exists()


def _drifting_doc(doc, run, runs, change, families):
    """Return ``doc`` as run ``run`` of ``runs``: all criticals measured, ``families`` drift."""
    out = copy.deepcopy(doc)
    out['provenance']['start_ns'] = doc['provenance']['start_ns'] + run * 86400 * 10 ** 9
    comparisons = []
    for c in out['critical_speed_comparison']:
        if c['predicted_rpm'] > 6000.0 or c['predicted_rpm'] < 1000.0:
            continue
        share = change * run / (runs - 1) if c['family'] in families else 0.0
        # A small alternating scatter, the same for every mode: not a trend.
        scatter = 0.001 * (-1) ** run
        c.update(status='matched', measured_rpm=c['predicted_rpm'] * (1 + share + scatter),
                 measured_af=c['predicted_af'], error_pct=-100 * (share + scatter),
                 required_margin_pct=15.0, time_within_margin_s=1.0 + run)
        comparisons.append(c)
    out['critical_speed_comparison'] = comparisons
    return out


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_trends_find_the_stiffening_mounts(summary_doc, tmp_path):
    """Body modes moving +3 % over 5 runs: they drift, the rest is stable, the mounts move."""
    target = str(tmp_path / 'cat.sqlite')
    text = open(CONFIG).read()
    with catalog.open_catalog(target) as cat:
        for run in range(5):
            key = catalog.RunKey(f'{run:064x}', catalog.config_sha256(text), f'/bags/run{run}',
                                 CONFIG, text)
            cat.write_run(key, _drifting_doc(summary_doc, run, 5, 0.03, {'body'}))
        doc = trends(cat, tolerance=0.01)
    assert doc['x_is_time'] and [r['x'] for r in doc['runs']] == [0.0, 1.0, 2.0, 3.0, 4.0]
    verdicts = {m['mode_index']: m for m in doc['modes']}
    body = [m for m in verdicts.values() if m['family'] == 'body']
    other = [m for m in verdicts.values() if m['family'] != 'body']
    assert body and other
    for m in body:
        assert m['verdict'] == 'drifting up', m
        assert m['change_pct'] == pytest.approx(3.0, abs=0.3)
    for m in other:
        assert m['verdict'] == 'stable', m
        assert abs(m['change_pct']) < 0.3
    cal = doc['calibration']
    assert cal['parameter'] == MOUNTS
    # Body modes on the mounts: f ~ sqrt(k), a +3 % frequency needs about +6 % stiffness.
    assert 4.0 < cal['change_pct'] < 9.0
    assert [r['alarm_counts'] for r in doc['runs']][0] == {
        level: sum(e['level'] == level for e in summary_doc['alarms']['events'])
        for level in ('WARN', 'ERROR', 'STALE')}
    paths = write_trends(target, str(tmp_path / 'trends'), tolerance=0.05)
    page = open(paths[1]).read()
    assert page.count('<img ') == 2 + len(doc['criticals'])
    assert 'data:image/png;base64,' in page and 'no calibration suggested' in page
    written = json.load(open(paths[0]))
    assert {m['verdict'] for m in written['modes']} == {'stable'}


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_trends_with_few_runs_say_so(summary_doc, tmp_path):
    """Two runs cannot show a trend: the verdict says too few runs, nothing is calibrated."""
    target = str(tmp_path / 'cat.sqlite')
    with catalog.open_catalog(target) as cat:
        for run in range(2):
            key = catalog.RunKey(f'{run:064x}', 'c' * 64, f'/bags/run{run}', CONFIG, 'rig: x\n')
            cat.write_run(key, _drifting_doc(summary_doc, run, 2, 0.05, {'body'}))
        doc = trends(cat)
    assert {m['verdict'] for m in doc['modes']} == {'too few runs (2 < 3)'}
    assert doc['calibration'] is None
