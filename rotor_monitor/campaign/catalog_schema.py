"""
Tables of the run catalog (SQLAlchemy 2 Core metadata).

SI units or the unit in the column name; rpm and Hz for speeds:

* ``runs`` one replay of one bag with one config; key (``bag_sha256``,
  ``config_sha256``): a re-replay replaces the run. ``status``
  :data:`OK_STATUS` or :data:`FAILED_STATUS` (``error`` says why); rig, bag
  and config (its text), time span, speed range, data-quality counters,
  software version, report folder;
* ``predicted_criticals`` every predicted critical speed of the run;
* ``critical_comparisons`` each predicted critical against its paired
  measured resonance: error, AF, margin, time inside the margin;
* ``measured_resonances`` every identified resonance, ``paired`` when a
  prediction explains it;
* ``alarm_events`` the alarm history.

This is the schema at the head revision; its history is the Alembic
migrations (:mod:`rotor_monitor.campaign.migrations`), and test_catalog checks
that the head migration creates exactly these tables. What of a replay
summary each column holds is :mod:`rotor_monitor.campaign.catalog_rows`.
"""
from sqlalchemy import (
    BigInteger,
    Boolean,
    Column,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
)

OK_STATUS = 'ok'
FAILED_STATUS = 'failed'


def _run_id() -> Column:
    """Return the run_id column of a child table (its rows are deleted with their run)."""
    return Column('run_id', Integer, ForeignKey('runs.id', ondelete='CASCADE'), nullable=False)


def _mode_columns() -> list[Column]:
    """Return the columns naming a predicted critical: order, mode, family, whirl."""
    return [Column('order', Float, nullable=False),
            Column('mode_index', Integer, nullable=False),
            Column('family', String(32), nullable=False),
            Column('whirl', String(16), nullable=False)]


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
    _run_id(), *_mode_columns(),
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
    _run_id(), *_mode_columns(),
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
    _run_id(),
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
    _run_id(),
    Column('t_s', Float, nullable=False),
    Column('source', String(128), nullable=False),
    Column('level', String(8), nullable=False),
    Column('kind', String(32), nullable=False),
    Column('message', Text, nullable=False),
)
Index('ix_alarm_events_run', alarm_events.c.run_id)

CHILD_TABLES = (predicted_criticals, critical_comparisons, measured_resonances, alarm_events)
