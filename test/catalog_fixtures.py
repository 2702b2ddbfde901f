"""
Shared fixtures of the catalog and campaign tests: small simulated bags, a real PostgreSQL.

``bags`` simulates short run-ups once per session (kept in the session's
``h15_dir``, so test_catalog and test_campaign share them);
``postgres_server`` starts a PostgreSQL 15 server with ``initdb`` +
``pg_ctl`` in a temporary directory on a free port of 127.0.0.1, as an
unprivileged user when the tests run as root; ``catalog_target`` gives a
fresh SQLite file or a fresh PostgreSQL database per test.
"""
import json
import os
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import uuid

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG = str(ROOT / 'config' / 'example_rig.yaml')
PG_BIN_DIRS = ('/usr/local/bin', '/usr/lib/postgresql/15/bin')
# Bag seconds of each simulated run-up: enough to cross the first criticals, a few s to replay.
BAG_S = 8


def _simulate(path, seed, perturb='5%'):
    """Write a short simulated 1000 -> 6000 rpm run-up bag to ``path``."""
    from rotor_monitor.cli import main
    rc = main(['simulate', '--config', CONFIG, '--truth-perturb', perturb, '--seed', str(seed),
               '--sample-rate', '2048 Hz', '--profile', f'runup:1000:6000:{BAG_S}s',
               '--bag', str(path)])
    assert rc == 0


@pytest.fixture(scope='session')
def h15_dir():
    """
    Return this session's work directory of the catalog/campaign tests (removed at the end).

    Not under pytest's base temp: parallel pytest sessions of one user prune each other's.
    """
    path = Path(tempfile.mkdtemp(prefix='h15_campaign_'))
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope='session')
def bags(h15_dir):
    """Return {'good': [two bag dirs], 'damaged': a bag whose mcap is cut short}."""
    base = h15_dir / 'bags'
    done = base / 'done.json'
    if not done.exists():
        base.mkdir()
        good = [base / f'run_{i}' for i in range(2)]
        for i, path in enumerate(good):
            _simulate(path, seed=i, perturb=f'{4 + i}%')
        damaged = base / 'damaged'
        shutil.copytree(good[0], damaged)
        mcap = next(damaged.glob('*.mcap'))
        data = mcap.read_bytes()
        mcap.write_bytes(b'\x89MCAP0\r\n' + b'\x00' * 64 + data[len(data) // 2:])
        done.write_text(json.dumps({'good': [str(p) for p in good], 'damaged': str(damaged)}))
    return json.loads(done.read_text())


@pytest.fixture(scope='session')
def summary_doc(bags, h15_dir):
    """Return the replay summary (summary.json) of the first good bag."""
    path = h15_dir / 'summary.json'
    if not path.exists():
        from rotor_monitor.offline.replay import replay, ReplaySettings
        from rotor_monitor.offline.report import jsonable, summary
        result = replay(bags['good'][0], CONFIG, ReplaySettings(progress=False, parallel=False))
        path.write_text(json.dumps(jsonable(summary(result))))
    return json.loads(path.read_text())


def _pg_binary(name):
    """Return the path of a PostgreSQL program, or None."""
    for directory in PG_BIN_DIRS:
        candidate = Path(directory) / name
        if candidate.is_file():
            return str(candidate)
    return shutil.which(name)


def _free_port():
    """Return a free TCP port of 127.0.0.1."""
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


@pytest.fixture(scope='session')
def postgres_server():
    """
    Start a real PostgreSQL server for the session; return its base URL (no database).

    Runs as ``nobody`` when the tests run as root (PostgreSQL refuses root).
    """
    initdb, pg_ctl = _pg_binary('initdb'), _pg_binary('pg_ctl')
    if not (initdb and pg_ctl):
        pytest.skip(f'no PostgreSQL binaries (initdb, pg_ctl) in {PG_BIN_DIRS} or on PATH')
    root = Path(f'/tmp/h15_pg_{uuid.uuid4().hex[:8]}')
    root.mkdir(mode=0o755)
    data = root / 'data'
    prefix = []
    if os.geteuid() == 0:
        shutil.chown(root, 'nobody', 'nogroup')
        prefix = ['runuser', '-u', 'nobody', '--']
    port = _free_port()
    # cwd: the unprivileged user may not enter the caller's directory.
    subprocess.run(prefix + [initdb, '-D', str(data), '-U', 'postgres', '--auth=trust',
                             '-E', 'UTF8', '--no-sync'], check=True, capture_output=True,
                   cwd=root)
    options = f'-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off'
    subprocess.run(prefix + [pg_ctl, '-D', str(data), '-o', options, '-l',
                             str(root / 'server.log'), '-w', '-t', '60', 'start'],
                   check=True, capture_output=True, cwd=root)
    try:
        yield f'postgresql://postgres@127.0.0.1:{port}'
    finally:
        pid_file = data / 'postmaster.pid'
        pid = int(pid_file.read_text().split()[0]) if pid_file.exists() else 0
        subprocess.run(prefix + [pg_ctl, '-D', str(data), '-m', 'immediate', '-w', 'stop'],
                       capture_output=True, cwd=root)
        if pid and pid_file.exists():
            os.kill(pid, signal.SIGQUIT)  # the server this fixture started: immediate stop
        shutil.rmtree(root, ignore_errors=True)


def new_database(server_url):
    """Create an empty database on the server; return its URL."""
    import psycopg
    name = f'catalog_{uuid.uuid4().hex[:10]}'
    with psycopg.connect(server_url + '/postgres', autocommit=True) as connection:
        connection.execute(f'CREATE DATABASE {name}')
    return f'{server_url}/{name}'


@pytest.fixture(params=['sqlite', 'postgresql'])
def catalog_target(request, tmp_path):
    """Return a fresh ``--catalog`` value: an SQLite file, or a new PostgreSQL database."""
    if request.param == 'sqlite':
        return str(tmp_path / 'catalog.sqlite')
    return new_database(request.getfixturevalue('postgres_server'))


def wait_for(predicate, timeout_s=120.0):
    """Poll ``predicate`` until it is true; fail after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f'not reached within {timeout_s} s')
