"""
Run catalog: every replay of a test campaign as rows of one database.

SQLAlchemy 2 Core. An embedded SQLite file by default
(:func:`default_catalog_url`: ``$XDG_DATA_HOME/rotor_monitor/catalog.sqlite``,
else ``~/.local/share/rotor_monitor/catalog.sqlite``); a
``postgresql://`` URL stores the same schema in PostgreSQL through
psycopg 3. The schema is versioned with Alembic
(:mod:`rotor_monitor.campaign.migrations`): :func:`open_catalog` upgrades a
catalog to the head revision before use.

Tables (SI units or the unit in the column name; rpm and Hz for speeds):

* ``runs`` one replay of one bag with one config; key (``bag_sha256``,
  ``config_sha256``): a re-replay replaces the run. ``status`` 'ok' or
  'failed' (``error`` says why); rig, bag and config (its text), time span,
  speed range, data-quality counters, software version, report folder;
* ``predicted_criticals`` every predicted critical speed of the run;
* ``critical_comparisons`` each predicted critical against its paired
  measured resonance: error, AF, margin, time inside the margin;
* ``measured_resonances`` every identified resonance, ``paired`` when a
  prediction explains it;
* ``alarm_events`` the alarm history.

Writes (:meth:`Catalog.write_run`) are one transaction: a run is in the
catalog whole or not at all. Concurrent writers are safe: the run row is
an upsert (``INSERT ... ON CONFLICT DO UPDATE``, which locks the row in
PostgreSQL); SQLite runs in WAL mode, takes its write lock at BEGIN
(``BEGIN IMMEDIATE``) with a busy timeout, and a write that still finds
the database locked is retried.
"""
from dataclasses import dataclass
import datetime as dt
import hashlib
from importlib.metadata import PackageNotFoundError, version
import json
import math
import os
from pathlib import Path
import random
import time
from typing import Any, Iterable, Optional

from rotor_model.errors import RotorModelError
from sqlalchemy import (
    BigInteger,
    Boolean,
    Column,
    create_engine,
    DateTime,
    delete,
    event,
    Float,
    ForeignKey,
    Index,
    insert,
    Integer,
    MetaData,
    select,
    String,
    Table,
    Text,
    text,
    UniqueConstraint,
)
from sqlalchemy.engine import Connection, Engine, make_url
from sqlalchemy.exc import ArgumentError, NoSuchModuleError, OperationalError, SQLAlchemyError

NS = 1_000_000_000
OK_STATUS = 'ok'
FAILED_STATUS = 'failed'
# SQLite: how long a writer waits for the lock, and how often a locked write is retried.
BUSY_TIMEOUT_MS = 30000
WRITE_ATTEMPTS = 8
# PostgreSQL advisory lock that serialises schema upgrades (any constant unique to us).
UPGRADE_LOCK_KEY = 0x726F746F72  # 'rotor'

metadata = MetaData()

runs = Table(
    'runs', metadata,
    Column('id', Integer, primary_key=True, autoincrement=True),
    Column('bag_sha256', String(64), nullable=False),
    Column('config_sha256', String(64), nullable=False),
    Column('status', String(16), nullable=False),
    Column('error', Text, nullable=False, default=''),
    Column('rig', Text, nullable=False, default=''),
    Column('bag_path', Text, nullable=False),
    Column('config_path', Text, nullable=False),
    Column('config_text', Text, nullable=False),
    Column('params_text', Text, nullable=False, default=''),
    Column('start_ns', BigInteger),
    Column('end_ns', BigInteger),
    Column('duration_s', Float),
    Column('speed_min_rpm', Float),
    Column('speed_max_rpm', Float),
    Column('wall_s', Float),
    Column('stream_gap_s', Float),
    Column('speed_gap_s', Float),
    Column('sensor_problem_s', Float),
    Column('damaged', Text, nullable=False, default=''),
    Column('missing_json', Text, nullable=False, default='[]'),
    Column('counters_json', Text, nullable=False, default='{}'),
    Column('software_version', String(64), nullable=False),
    Column('report_dir', Text, nullable=False, default=''),
    Column('written_at', DateTime(timezone=True), nullable=False),
    UniqueConstraint('bag_sha256', 'config_sha256', name='uq_runs_bag_config'),
)
Index('ix_runs_rig', runs.c.rig)

predicted_criticals = Table(
    'predicted_criticals', metadata,
    Column('run_id', Integer, ForeignKey('runs.id', ondelete='CASCADE'), nullable=False),
    Column('order', Float, nullable=False),
    Column('mode_index', Integer, nullable=False),
    Column('family', String(32), nullable=False),
    Column('whirl', String(16), nullable=False),
    Column('rpm', Float, nullable=False),
    Column('frequency_hz', Float, nullable=False),
    Column('damping_ratio', Float),
    Column('amplification_factor', Float),
    Column('required_margin_pct', Float),
    Column('actual_margin_pct', Float),
)
Index('ix_predicted_criticals_run', predicted_criticals.c.run_id)

critical_comparisons = Table(
    'critical_comparisons', metadata,
    Column('run_id', Integer, ForeignKey('runs.id', ondelete='CASCADE'), nullable=False),
    Column('order', Float, nullable=False),
    Column('mode_index', Integer, nullable=False),
    Column('family', String(32), nullable=False),
    Column('whirl', String(16), nullable=False),
    Column('status', String(32), nullable=False),
    Column('predicted_rpm', Float, nullable=False),
    Column('predicted_af', Float),
    Column('measured_rpm', Float),
    Column('measured_af', Float),
    Column('error_pct', Float),
    Column('required_margin_pct', Float),
    Column('actual_margin_pct', Float),
    Column('margin_ok', Boolean),
    Column('time_within_margin_s', Float),
)
Index('ix_critical_comparisons_run', critical_comparisons.c.run_id)

measured_resonances = Table(
    'measured_resonances', metadata,
    Column('run_id', Integer, ForeignKey('runs.id', ondelete='CASCADE'), nullable=False),
    Column('order', Float, nullable=False),
    Column('rpm', Float, nullable=False),
    Column('frequency_hz', Float, nullable=False),
    Column('amplification_factor', Float),
    Column('channel', String(64), nullable=False),
    Column('method', String(32), nullable=False),
    Column('paired', Boolean, nullable=False),
)
Index('ix_measured_resonances_run', measured_resonances.c.run_id)

alarm_events = Table(
    'alarm_events', metadata,
    Column('run_id', Integer, ForeignKey('runs.id', ondelete='CASCADE'), nullable=False),
    Column('t_s', Float, nullable=False),
    Column('source', String(128), nullable=False),
    Column('level', String(8), nullable=False),
    Column('kind', String(32), nullable=False),
    Column('message', Text, nullable=False),
)
Index('ix_alarm_events_run', alarm_events.c.run_id)

CHILD_TABLES = (predicted_criticals, critical_comparisons, measured_resonances, alarm_events)


def software_version() -> str:
    """Return the installed rotor_monitor version ('unknown' when not installed)."""
    try:
        return version('rotor_monitor')
    except PackageNotFoundError:
        return 'unknown'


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


def _num(value: Any) -> Optional[float]:
    """Return a finite float, or None (JSON null, NaN, missing)."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def bag_sha256(path: str) -> str:
    """
    Return the content hash of a bag: its file, or every file of its directory.

    A directory hashes each file's name and content hash in name order, so
    a copied or moved bag keeps its hash. Raises RotorModelError naming the
    path when it cannot be read.
    """
    from rotor_monitor.offline.replay import sha256_of
    path = Path(path)
    digest = hashlib.sha256()
    try:
        files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
        for p in files:
            digest.update(f'{p.name}\0{sha256_of(p)}\0'.encode())
    except OSError as err:
        raise RotorModelError(f'bag {path}: cannot read ({err.strerror or err})') from None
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


def _run_row(key: RunKey, doc: Optional[dict], error: str, report_dir: str) -> dict:
    """Return the ``runs`` row of a replay summary ``doc`` (None for a failed run)."""
    row = {'bag_sha256': key.bag_sha256, 'config_sha256': key.config_sha256,
           'status': FAILED_STATUS if doc is None else OK_STATUS, 'error': error,
           'bag_path': key.bag_path, 'config_path': key.config_path,
           'config_text': key.config_text, 'params_text': key.params_text,
           'software_version': software_version(), 'report_dir': report_dir,
           'written_at': dt.datetime.now(dt.timezone.utc), 'rig': '', 'start_ns': None,
           'end_ns': None, 'duration_s': None, 'speed_min_rpm': None, 'speed_max_rpm': None,
           'wall_s': None, 'stream_gap_s': None, 'speed_gap_s': None,
           'sensor_problem_s': None, 'damaged': '', 'missing_json': '[]',
           'counters_json': '{}'}
    if doc is None:
        return row
    prov, rep, cov = doc['provenance'], doc['replay'], doc['coverage']
    low, high = (rep.get('measured_speed_range_rpm') or [None, None])[:2]
    row.update(
        rig=doc['rig'], start_ns=prov.get('start_ns'), end_ns=prov.get('end_ns'),
        duration_s=_num(rep['data_s']), speed_min_rpm=_num(low), speed_max_rpm=_num(high),
        wall_s=_num(rep['wall_s']), stream_gap_s=_num(cov['stream_gap_total_s']),
        speed_gap_s=_num(cov['speed_gap_total_s']),
        sensor_problem_s=sum(kind['total_s'] for problems in cov['sensor_problems'].values()
                             for kind in problems.values()),
        damaged=cov.get('damaged') or '', missing_json=json.dumps(doc['missing']),
        counters_json=json.dumps(doc['counters']))
    return row


def _child_rows(run_id: int, doc: dict) -> dict:
    """Return {table: [rows]} of a replay summary ``doc``."""
    paired = {(round(c['order'], 6), round(c['measured_rpm'], 3))
              for c in doc['critical_speed_comparison'] if c.get('measured_rpm') is not None}
    return {
        predicted_criticals: [
            {'run_id': run_id, 'order': c['order'], 'mode_index': c['mode_index'],
             'family': c['family'], 'whirl': c['whirl'], 'rpm': c['rpm'],
             'frequency_hz': c['frequency_hz'], 'damping_ratio': _num(c.get('damping_ratio')),
             'amplification_factor': _num(c.get('amplification_factor')),
             'required_margin_pct': _num(c.get('required_margin_pct')),
             'actual_margin_pct': _num(c.get('actual_margin_pct'))}
            for c in doc['predicted_critical_speeds']],
        critical_comparisons: [
            {'run_id': run_id, 'order': c['order'], 'mode_index': c['mode_index'],
             'family': c['family'], 'whirl': c['whirl'], 'status': c['status'],
             'predicted_rpm': c['predicted_rpm'], 'predicted_af': _num(c.get('predicted_af')),
             'measured_rpm': _num(c.get('measured_rpm')),
             'measured_af': _num(c.get('measured_af')), 'error_pct': _num(c.get('error_pct')),
             'required_margin_pct': _num(c.get('required_margin_pct')),
             'actual_margin_pct': _num(c.get('actual_margin_pct')),
             'margin_ok': c.get('margin_ok'),
             'time_within_margin_s': _num(c.get('time_within_margin_s'))}
            for c in doc['critical_speed_comparison']],
        measured_resonances: [
            {'run_id': run_id, 'order': m['order'], 'rpm': m['rpm'],
             'frequency_hz': m['frequency_hz'],
             'amplification_factor': _num(m.get('amplification_factor')),
             'channel': m.get('channel') or '', 'method': m.get('method') or '',
             'paired': (round(m['order'], 6), round(m['rpm'], 3)) in paired}
            for m in doc['measured_resonances']],
        alarm_events: [
            {'run_id': run_id, 't_s': e['t_s'], 'source': e['source'], 'level': e['level'],
             'kind': e['kind'], 'message': e['message']}
            for e in doc['alarms']['events']],
    }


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
        row = _run_row(key, doc, error, report_dir)
        dialect = connection.dialect.name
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
            for table, rows in _child_rows(run_id, doc).items():
                if rows:
                    connection.execute(insert(table), rows)
        return run_id

    def find_run(self, key: RunKey) -> Optional[dict]:
        """Return the run row of ``key`` as a dict, or None when it is not in the catalog."""
        with self.engine.connect() as connection:
            row = connection.execute(select(runs).where(
                runs.c.bag_sha256 == key.bag_sha256,
                runs.c.config_sha256 == key.config_sha256)).mappings().first()
        return None if row is None else dict(row)

    def runs(self, rig: str = '', status: str = '') -> list:
        """Return the run rows (dicts), oldest data first; filter by ``rig`` / ``status``."""
        query = select(runs).order_by(runs.c.start_ns, runs.c.id)
        if rig:
            query = query.where(runs.c.rig == rig)
        if status:
            query = query.where(runs.c.status == status)
        with self.engine.connect() as connection:
            return [dict(r) for r in connection.execute(query).mappings()]

    def rows(self, table: Table, run_ids: Iterable[int]) -> list:
        """Return the child-table records of the given runs, as dicts."""
        ids = list(run_ids)
        if not ids:
            return []
        with self.engine.connect() as connection:
            return [dict(r) for r in connection.execute(
                select(table).where(table.c.run_id.in_(ids))).mappings()]

    def counts(self) -> dict:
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
                                  f'({_one_line(err.orig)})') from None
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
