"""
Run catalog: every replay of a test campaign as rows of one database.

SQLAlchemy 2 Core. An embedded SQLite file by default
(:func:`default_catalog_path`: ``$XDG_DATA_HOME/rotor_monitor/catalog.sqlite``,
else ``~/.local/share/rotor_monitor/catalog.sqlite``); a
``postgresql://`` URL stores the same schema in PostgreSQL through
psycopg 3. The schema is versioned with Alembic
(:mod:`rotor_monitor.campaign.migrations`): :func:`open_catalog` upgrades a
catalog to the head revision before use. The tables are
:mod:`rotor_monitor.campaign.catalog_schema`, what a run writes into them
:mod:`rotor_monitor.campaign.catalog_rows`.

Writes (:meth:`Catalog.write_run`) are one transaction: a run is in the
catalog whole or not at all. Concurrent writers are safe: the run row is
an upsert (``INSERT ... ON CONFLICT DO UPDATE``, which locks the row in
PostgreSQL); SQLite runs in WAL mode, takes its write lock at BEGIN
(``BEGIN IMMEDIATE``) with a busy timeout, and a write that still finds
the database locked is retried.
"""
from collections.abc import Iterable
from dataclasses import dataclass
import hashlib
import os
from pathlib import Path
import random
import time
from typing import Any, Optional

from rotor_model.errors import RotorModelError
from rotor_monitor.campaign.catalog_rows import child_rows, run_row
from rotor_monitor.campaign.catalog_schema import CHILD_TABLES, runs
from sqlalchemy import create_engine, delete, event, insert, select, Table, text
from sqlalchemy.engine import Connection, Engine, make_url
from sqlalchemy.exc import ArgumentError, NoSuchModuleError, OperationalError, SQLAlchemyError

# SQLite: how long a writer waits for the lock, and how often a locked write is retried.
BUSY_TIMEOUT_MS = 30000
WRITE_ATTEMPTS = 8
# PostgreSQL advisory lock that serialises schema upgrades (any constant unique to us).
UPGRADE_LOCK_KEY = 0x726F746F72  # 'rotor'


def default_catalog_path() -> Path:
    """Return the default SQLite catalog file: the user's data directory (XDG)."""
    base = os.environ.get('XDG_DATA_HOME') or os.path.join(os.path.expanduser('~'), '.local',
                                                           'share')
    return Path(base) / 'rotor_monitor' / 'catalog.sqlite'


def catalog_url(target: str = '') -> str:
    """
    Return the SQLAlchemy URL of a ``--catalog`` value.

    '' = :func:`default_catalog_path`; a path = an SQLite file there;
    ``postgresql://`` / ``postgres://`` = PostgreSQL through psycopg 3; any
    other ``dialect+driver://`` URL is passed on. Raises RotorModelError
    for a URL SQLAlchemy cannot parse.
    """
    target = str(target or default_catalog_path())
    if '://' not in target:
        return 'sqlite:///' + os.path.abspath(os.path.expanduser(target))
    for scheme in ('postgresql://', 'postgres://'):
        if target.startswith(scheme):
            target = 'postgresql+psycopg://' + target[len(scheme):]
    try:
        make_url(target)
    except ArgumentError as err:
        raise RotorModelError(f'--catalog {target!r}: not a database URL ({err}); give a '
                              'file path or postgresql://user@host:port/db') from None
    return target


def display_url(url: Any) -> str:
    """Return a URL (string or sqlalchemy URL) with any password hidden, for output."""
    return make_url(url).render_as_string(hide_password=True)


def _sqlite_engine(url: str) -> Engine:
    """Return an SQLite engine in WAL mode that takes its write lock at BEGIN."""
    path = make_url(url).database
    if path and path != ':memory:':
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(url, connect_args={'timeout': BUSY_TIMEOUT_MS / 1000.0})

    @event.listens_for(engine, 'connect')
    def _connect(dbapi_connection, _record):
        # pysqlite's own transaction handling would BEGIN late (deferred); we BEGIN ourselves.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute('PRAGMA journal_mode=WAL')
        cursor.execute(f'PRAGMA busy_timeout={BUSY_TIMEOUT_MS}')
        cursor.execute('PRAGMA foreign_keys=ON')
        cursor.close()

    @event.listens_for(engine, 'begin')
    def _begin(connection):
        # IMMEDIATE: two writers queue on the lock instead of deadlocking on an upgrade.
        connection.exec_driver_sql('BEGIN IMMEDIATE')

    return engine


def make_engine(target: str = '') -> Engine:
    """Return the SQLAlchemy engine of a ``--catalog`` value (see :func:`catalog_url`)."""
    url = catalog_url(target)
    try:
        if make_url(url).get_backend_name() == 'sqlite':
            return _sqlite_engine(url)
        return create_engine(url, pool_pre_ping=True)
    except (ArgumentError, NoSuchModuleError, ImportError) as err:
        raise RotorModelError(f'--catalog {display_url(url)}: cannot use this database '
                              f'({err}); give a file path or postgresql://user@host:port/db'
                              ) from None


def upgrade(engine: Engine) -> None:
    """
    Bring the catalog's schema to the Alembic head revision (creates it when empty).

    Two processes opening a new catalog at once must not both create it:
    PostgreSQL serialises the upgrade on an advisory lock held to the end of
    its transaction, SQLite on the write lock its BEGIN IMMEDIATE takes.
    """
    from alembic import command
    from rotor_monitor.campaign.migrations import alembic_config
    with engine.begin() as connection:
        if connection.dialect.name == 'postgresql':
            connection.execute(text('SELECT pg_advisory_xact_lock(:key)'),
                               {'key': UPGRADE_LOCK_KEY})
        config = alembic_config()
        config.attributes['connection'] = connection
        command.upgrade(config, 'head')


def _is_locked(err: OperationalError) -> bool:
    """Return True when an OperationalError is SQLite's 'database is locked' (retry it)."""
    return 'locked' in str(err.orig).lower() or 'busy' in str(err.orig).lower()


def _one_line(err: BaseException) -> str:
    """Return an error's message on one line (drivers' messages span several)."""
    return ' '.join(str(err).split())


def bag_sha256(path: str) -> str:
    """
    Return the content hash of a bag: its file, or every file of its directory.

    A directory hashes each file's name and content hash in name order, so
    a copied or moved bag keeps its hash. Raises RotorModelError naming the
    path when it cannot be read.
    """
    from rotor_monitor.offline.replay import sha256_of
    bag = Path(path)
    digest = hashlib.sha256()
    try:
        files = sorted(p for p in bag.iterdir() if p.is_file()) if bag.is_dir() else [bag]
        for p in files:
            digest.update(f'{p.name}\0{sha256_of(p)}\0'.encode())
    except OSError as err:
        raise RotorModelError(f'bag {bag}: cannot read ({err.strerror or err})') from None
    return digest.hexdigest()


def config_sha256(config_text: str, params_text: str = '') -> str:
    """Return the hash of what decides a run's result: rig config and comparator parameters."""
    return hashlib.sha256(config_text.encode() + b'\0' + params_text.encode()).hexdigest()


@dataclass(frozen=True)
class RunKey:
    """
    What identifies a run: the bag's and the config's content hashes.

    ``config_text`` / ``params_text`` the rig config YAML and the comparator
    parameters YAML ('' = node defaults) the key was made from.
    """

    bag_sha256: str
    config_sha256: str
    bag_path: str
    config_path: str
    config_text: str
    params_text: str = ''


def run_key(bag: str, config: str, params_file: str = '') -> RunKey:
    """Return the RunKey of replaying ``bag`` with rig ``config`` and comparator parameters."""
    texts = []
    for option, path in (('--config', config), ('--params-file', params_file)):
        if not path:
            texts.append('')
            continue
        try:
            texts.append(Path(path).read_text())
        except (OSError, UnicodeDecodeError) as err:
            raise RotorModelError(f'{option} {path}: cannot read ({err})') from None
    return RunKey(bag_sha256(bag), config_sha256(*texts), str(bag), str(config), *texts)


class Catalog:
    """
    A run catalog on an SQLAlchemy engine (see the module docstring for the schema).

    Use :func:`open_catalog`; close with :meth:`close` or a ``with`` block.
    """

    def __init__(self, engine: Engine):
        """Wrap ``engine`` (its schema must be at the head revision)."""
        self.engine = engine

    @property
    def url(self) -> str:
        """Return the catalog's URL with any password hidden."""
        return self.engine.url.render_as_string(hide_password=True)

    def __enter__(self) -> 'Catalog':
        """Return self."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the engine's connections."""
        self.close()

    def close(self) -> None:
        """Close the engine's pooled connections."""
        self.engine.dispose()

    def write_run(self, key: RunKey, doc: Optional[dict] = None, error: str = '',
                  report_dir: str = '') -> int:
        """
        Write one run in one transaction, replacing the run of the same key; return its id.

        ``doc`` the replay summary (:func:`rotor_monitor.offline.report.summary`), or
        None with ``error`` for a run that failed. A lock held by another
        writer is waited for and retried; any other error leaves the catalog
        as it was and raises.
        """
        for attempt in range(WRITE_ATTEMPTS):
            try:
                with self.engine.begin() as connection:
                    return self._write(connection, key, doc, error, report_dir)
            except OperationalError as err:
                if not _is_locked(err) or attempt == WRITE_ATTEMPTS - 1:
                    raise
                time.sleep(random.uniform(0.05, 0.5) * (attempt + 1))
        raise AssertionError('unreachable')

    def _write(self, connection: Connection, key: RunKey, doc: Optional[dict], error: str,
               report_dir: str) -> int:
        """Upsert the run row (locks it), replace its child rows; return the run id."""
        row = run_row(key, doc, error, report_dir)
        dialect = connection.dialect.name
        upsert: Any  # postgresql's or sqlite's insert: the same on_conflict_do_update
        if dialect == 'postgresql':
            from sqlalchemy.dialects.postgresql import insert as upsert
        elif dialect == 'sqlite':
            from sqlalchemy.dialects.sqlite import insert as upsert
        else:
            raise RotorModelError(f'catalog {self.url}: dialect {dialect!r} is not supported '
                                  '(use an SQLite file or postgresql://)')
        statement = upsert(runs).values(**row)
        key_columns = ('bag_sha256', 'config_sha256')
        statement = statement.on_conflict_do_update(
            index_elements=list(key_columns),
            set_={k: statement.excluded[k] for k in row if k not in key_columns})
        run_id = connection.execute(statement.returning(runs.c.id)).scalar_one()
        for table in CHILD_TABLES:
            connection.execute(delete(table).where(table.c.run_id == run_id))
        if doc is not None:
            for table, rows in child_rows(run_id, doc).items():
                if rows:
                    connection.execute(insert(table), rows)
        return run_id

    def find_run(self, key: RunKey) -> Optional[dict[str, Any]]:
        """Return the run row of ``key`` as a dict, or None when it is not in the catalog."""
        with self.engine.connect() as connection:
            row = connection.execute(select(runs).where(
                runs.c.bag_sha256 == key.bag_sha256,
                runs.c.config_sha256 == key.config_sha256)).mappings().first()
        return None if row is None else dict(row)

    def runs(self, rig: str = '', status: str = '') -> list[dict[str, Any]]:
        """Return the run rows (dicts), oldest data first; filter by ``rig`` / ``status``."""
        query = select(runs).order_by(runs.c.start_ns, runs.c.id)
        if rig:
            query = query.where(runs.c.rig == rig)
        if status:
            query = query.where(runs.c.status == status)
        with self.engine.connect() as connection:
            return [dict(r) for r in connection.execute(query).mappings()]

    def rows(self, table: Table, run_ids: Iterable[int]) -> list[dict[str, Any]]:
        """Return the child-table records of the given runs, as dicts."""
        ids = list(run_ids)
        if not ids:
            return []
        with self.engine.connect() as connection:
            return [dict(r) for r in connection.execute(
                select(table).where(table.c.run_id.in_(ids))).mappings()]

    def counts(self) -> dict[str, int]:
        """Return {table name: row count} of every table."""
        from sqlalchemy import func
        with self.engine.connect() as connection:
            return {t.name: connection.execute(select(func.count()).select_from(t)).scalar_one()
                    for t in (runs,) + CHILD_TABLES}


def open_catalog(target: str = '') -> Catalog:
    """
    Open (creating or upgrading) the catalog of a ``--catalog`` value; return it.

    Raises RotorModelError naming the catalog when it cannot be opened.
    """
    engine = make_engine(target)
    for attempt in range(WRITE_ATTEMPTS):
        try:
            upgrade(engine)
            break
        except OperationalError as err:
            if _is_locked(err) and attempt < WRITE_ATTEMPTS - 1:
                time.sleep(random.uniform(0.05, 0.5) * (attempt + 1))
                continue
            engine.dispose()
            raise RotorModelError(f'--catalog {display_url(engine.url)}: cannot open '
                                  f'({_one_line(err.orig or err)})') from None
        except SQLAlchemyError as err:
            engine.dispose()
            raise RotorModelError(f'--catalog {display_url(engine.url)}: cannot open '
                                  f'({_one_line(err)})') from None
    return Catalog(engine)


def record_replay(target: str, bag: str, config: str, params_file: str, doc: dict,
                  report_dir: str) -> str:
    """
    Write a finished replay (its summary ``doc``) into the catalog ``target``; say where.

    The run replaces an earlier replay of the same bag with the same config
    and comparator parameters. Returns e.g. ``'run 3 in sqlite:////home/u/...'``.
    """
    from rotor_monitor.offline.report import jsonable
    key = run_key(bag, config, params_file)
    with open_catalog(target) as catalog:
        run_id = catalog.write_run(key, jsonable(doc), report_dir=str(report_dir))
        return f'run {run_id} in {catalog.url}'
