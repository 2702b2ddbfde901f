"""Run catalog (rotor_monitor.campaign.catalog): schema, migrations, transactions, writers."""
import copy
import multiprocessing
import os
import signal
import subprocess
import sys

from catalog_fixtures import *  # noqa: F401,F403 - the shared pytest fixtures
from catalog_fixtures import CONFIG, wait_for
import pytest
from rotor_model.errors import RotorModelError
from rotor_monitor.campaign import catalog, catalog_schema
from rotor_monitor.campaign.migrations import INI
from sqlalchemy.exc import IntegrityError


def key_of(name, config='c'):
    """Return a RunKey whose hashes are made from ``name`` and ``config``."""
    return catalog.RunKey(catalog.config_sha256(name), catalog.config_sha256(config),
                          f'/bags/{name}', '/cfg/rig.yaml', f'rig: {config}\n')


def test_catalog_url_default_and_postgres(tmp_path, monkeypatch):
    """The default catalog is in the XDG data directory; postgresql:// uses psycopg 3."""
    monkeypatch.setenv('XDG_DATA_HOME', str(tmp_path))
    assert catalog.catalog_url('') == f'sqlite:///{tmp_path}/rotor_monitor/catalog.sqlite'
    monkeypatch.delenv('XDG_DATA_HOME')
    monkeypatch.setenv('HOME', str(tmp_path))
    assert catalog.default_catalog_path() == \
        tmp_path / '.local/share/rotor_monitor/catalog.sqlite'
    assert catalog.catalog_url('postgresql://u:pw@h:5/db') == 'postgresql+psycopg://u:pw@h:5/db'
    assert catalog.display_url('postgresql+psycopg://u:pw@h:5/db') == \
        'postgresql+psycopg://u:***@h:5/db'
    with pytest.raises(RotorModelError, match='--catalog nonsense://h/db: cannot use'):
        catalog.make_engine('nonsense://h/db')


@pytest.mark.slow
def test_migrations_create_and_upgrade_cleanly(catalog_target):
    """A new catalog is at head with the module's schema; ``alembic upgrade head`` runs clean."""
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext
    with catalog.open_catalog(catalog_target) as cat:
        cat.write_run(key_of('a'), None, error='boom')
    out = subprocess.run([os.path.join(os.path.dirname(sys.executable), 'alembic'), '-c', INI,
                          '-x', f'catalog={catalog_target}', 'upgrade', 'head'],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    current = subprocess.run([os.path.join(os.path.dirname(sys.executable), 'alembic'), '-c',
                              INI, '-x', f'catalog={catalog_target}', 'current'],
                             capture_output=True, text=True)
    assert '0001 (head)' in current.stdout, current.stdout + current.stderr
    with catalog.open_catalog(catalog_target) as cat:
        with cat.engine.connect() as connection:
            assert compare_metadata(MigrationContext.configure(connection),
                                    catalog_schema.metadata) == []
        assert cat.counts()['runs'] == 1


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_run_written_whole_and_replaced(catalog_target, summary_doc):
    """Every part of a summary lands in its table; the same key replaces, another adds."""
    doc = summary_doc
    with catalog.open_catalog(catalog_target) as cat:
        first = cat.write_run(key_of('bag1'), doc, report_dir='/r/1')
        again = cat.write_run(key_of('bag1'), doc, report_dir='/r/1b')
        other = cat.write_run(key_of('bag1', config='other'), doc)
        assert first == again != other
        counts = cat.counts()
        assert counts == {
            'runs': 2,
            'predicted_criticals': 2 * len(doc['predicted_critical_speeds']),
            'critical_comparisons': 2 * len(doc['critical_speed_comparison']),
            'measured_resonances': 2 * len(doc['measured_resonances']),
            'alarm_events': 2 * len(doc['alarms']['events'])}
        run = cat.find_run(key_of('bag1'))
        assert run['report_dir'] == '/r/1b' and run['status'] == 'ok'
        assert run['rig'] == doc['rig']
        assert run['duration_s'] == pytest.approx(doc['replay']['data_s'])
        assert run['start_ns'] == doc['provenance']['start_ns']
        assert [run['speed_min_rpm'], run['speed_max_rpm']] == pytest.approx(
            doc['replay']['measured_speed_range_rpm'])
        matched = [c for c in cat.rows(catalog_schema.critical_comparisons, [first])
                   if c['status'] == 'matched']
        expected = [c for c in doc['critical_speed_comparison'] if c['status'] == 'matched']
        assert sorted((c['order'], c['mode_index'], round(c['measured_rpm'], 6))
                      for c in matched) == \
            sorted((c['order'], c['mode_index'], round(c['measured_rpm'], 6)) for c in expected)
        paired = sum(r['paired'] for r in cat.rows(catalog_schema.measured_resonances, [first]))
        assert paired == len({(c['order'], round(c['measured_rpm'], 3)) for c in expected})
        # A failed replay of the same key replaces the run and leaves no child rows.
        cat.write_run(key_of('bag1'), None, error='bag1: damaged')
        assert cat.find_run(key_of('bag1'))['error'] == 'bag1: damaged'
        assert cat.counts()['alarm_events'] == len(doc['alarms']['events'])


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_failed_write_leaves_catalog_unchanged(catalog_target, summary_doc, monkeypatch):
    """A write that fails half-way (a bad alarm row) rolls back: the earlier run stays whole."""
    doc = summary_doc
    with catalog.open_catalog(catalog_target) as cat:
        cat.write_run(key_of('bag1'), doc, report_dir='/r/old')
        before = cat.counts()
        broken = copy.deepcopy(doc)
        broken['alarms']['events'][-1]['message'] = None   # NOT NULL: the last insert fails
        broken['replay']['data_s'] = 1.0
        with pytest.raises(IntegrityError):
            cat.write_run(key_of('bag1'), broken, report_dir='/r/new')
        with pytest.raises(IntegrityError):
            cat.write_run(key_of('bag2'), broken)
        assert cat.counts() == before
        run = cat.find_run(key_of('bag1'))
        assert run['report_dir'] == '/r/old'
        assert run['duration_s'] == pytest.approx(doc['replay']['data_s'])
        assert cat.find_run(key_of('bag2')) is None


def _writer(target, doc, name, runs, barrier):
    """Write ``runs`` runs of its own and the shared one, after the other writer is ready."""
    with catalog.open_catalog(target) as cat:
        barrier.wait(120)
        for i in range(runs):
            cat.write_run(key_of(f'{name}-{i}'), doc)
            cat.write_run(key_of('shared'), doc, report_dir=name)


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_two_writers_at_once(catalog_target, summary_doc):
    """Two processes writing at once: no error, no duplicate, every run whole."""
    context = multiprocessing.get_context('spawn')
    barrier = context.Barrier(2)
    writers = [context.Process(target=_writer,
                               args=(catalog_target, summary_doc, name, 6, barrier))
               for name in ('w1', 'w2')]
    for w in writers:
        w.start()
    for w in writers:
        w.join(240)
    assert [w.exitcode for w in writers] == [0, 0]
    with catalog.open_catalog(catalog_target) as cat:
        counts = cat.counts()
        assert counts['runs'] == 13
        assert counts['alarm_events'] == 13 * len(summary_doc['alarms']['events'])
        assert cat.find_run(key_of('shared'))['report_dir'] in ('w1', 'w2')


def _write_forever(target, doc):
    """Replace the same run again and again (until killed)."""
    with catalog.open_catalog(target) as cat:
        i = 0
        while True:
            cat.write_run(key_of(f'bag{i % 3}'), doc, report_dir=str(i))
            i += 1


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_writer_killed_mid_write_leaves_whole_runs(catalog_target, summary_doc):
    """SIGKILL during a stream of writes: every run in the catalog is whole."""
    context = multiprocessing.get_context('spawn')
    writer = context.Process(target=_write_forever, args=(catalog_target, summary_doc))
    writer.start()

    def written():
        with catalog.open_catalog(catalog_target) as cat:
            return cat.counts()['runs'] == 3
    try:
        wait_for(written)
    finally:
        os.kill(writer.pid, signal.SIGKILL)
        writer.join()
    events = len(summary_doc['alarms']['events'])
    with catalog.open_catalog(catalog_target) as cat:
        ids = [r['id'] for r in cat.runs()]
        assert len(ids) == 3
        per_run = [sum(1 for e in cat.rows(catalog_schema.alarm_events, [i])) for i in ids]
        criticals = [len(cat.rows(catalog_schema.predicted_criticals, [i])) for i in ids]
    assert per_run == [events] * 3
    assert criticals == [len(summary_doc['predicted_critical_speeds'])] * 3


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_replay_command_writes_the_run_once(bags, tmp_path, capsys):
    """``rotor-monitor replay --catalog`` writes the run; a second replay replaces it."""
    from rotor_monitor.cli import main
    target = str(tmp_path / 'cat.sqlite')
    argv = ['replay', bags['good'][1], '--config', CONFIG, '--report', str(tmp_path / 'r'),
            '--catalog', target, '--no-rerun', '--quiet', '--single-process']
    assert main(argv) == 0
    assert f'catalog: run 1 in sqlite:///{target}' in capsys.readouterr().out
    assert main(argv) == 0
    assert f'catalog: run 1 in sqlite:///{target}' in capsys.readouterr().out
    with catalog.open_catalog(target) as cat:
        (run,) = cat.runs()
        assert run['bag_sha256'] == catalog.bag_sha256(bags['good'][1])
        assert run['report_dir'] == str(tmp_path / 'r')


@pytest.mark.slow  # simulated bags / PostgreSQL: tens of seconds
def test_replay_killed_mid_replay_writes_no_run(bags, tmp_path):
    """A replay killed before its end leaves no run (and no catalog rows) behind."""
    target = str(tmp_path / 'cat.sqlite')
    report = tmp_path / 'r'
    process = subprocess.Popen(
        [os.path.join(os.path.dirname(sys.executable), 'rotor-monitor'), 'replay',
         bags['good'][0], '--config', CONFIG, '--report', str(report), '--catalog', target,
         '--quiet', '--single-process'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # replay.rrd appears when the replay has started reading the bag.
        wait_for(lambda: (report / 'replay.rrd').exists() or process.poll() is not None)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    assert process.returncode == -signal.SIGKILL, 'the replay ended before it was killed'
    with catalog.open_catalog(target) as cat:
        assert set(cat.counts().values()) == {0}


def test_unreachable_catalog_is_one_line_error(tmp_path, capsys):
    """A catalog that cannot be opened: exit 2 and one line naming it."""
    from rotor_monitor.cli import main
    target = 'postgresql://nobody@127.0.0.1:1/none'
    rc = main(['campaign', 'report', '--catalog', target, '--out', str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert 'postgresql+psycopg://nobody@127.0.0.1:1/none: cannot open' in err
