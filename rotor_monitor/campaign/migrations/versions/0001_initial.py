"""
Initial run catalog: runs, predicted criticals, comparisons, resonances, alarm events.

A migration is a frozen snapshot of the schema at its revision, so the
tables are spelled out here rather than taken from
rotor_monitor.campaign.catalog_schema (test_catalog checks that head matches its metadata).

Revision ID: 0001
Revises:
Create Date: 2026-12-17
"""
from alembic import op
import sqlalchemy as sa

revision = '0001'
down_revision = None
branch_labels = None
depends_on = None


def _run_fk():
    """Return the run_id column of a child table (deleted with its run)."""
    return sa.Column('run_id', sa.Integer, sa.ForeignKey('runs.id', ondelete='CASCADE'),
                     nullable=False)


def _mode_columns():
    """Return the columns naming a predicted critical: order, mode, family, whirl."""
    return [sa.Column('order', sa.Float, nullable=False),
            sa.Column('mode_index', sa.Integer, nullable=False),
            sa.Column('family', sa.String(32), nullable=False),
            sa.Column('whirl', sa.String(16), nullable=False)]


def upgrade() -> None:
    """Create the tables."""
    op.create_table(
        'runs',
        sa.Column('id', sa.Integer, primary_key=True, autoincrement=True),
        sa.Column('bag_sha256', sa.String(64), nullable=False),
        sa.Column('config_sha256', sa.String(64), nullable=False),
        sa.Column('status', sa.String(16), nullable=False),
        sa.Column('error', sa.Text, nullable=False),
        sa.Column('rig', sa.Text, nullable=False),
        sa.Column('bag_path', sa.Text, nullable=False),
        sa.Column('config_path', sa.Text, nullable=False),
        sa.Column('config_text', sa.Text, nullable=False),
        sa.Column('params_text', sa.Text, nullable=False),
        sa.Column('start_ns', sa.BigInteger),
        sa.Column('end_ns', sa.BigInteger),
        sa.Column('duration_s', sa.Float),
        sa.Column('speed_min_rpm', sa.Float),
        sa.Column('speed_max_rpm', sa.Float),
        sa.Column('wall_s', sa.Float),
        sa.Column('stream_gap_s', sa.Float),
        sa.Column('speed_gap_s', sa.Float),
        sa.Column('sensor_problem_s', sa.Float),
        sa.Column('damaged', sa.Text, nullable=False),
        sa.Column('missing_json', sa.Text, nullable=False),
        sa.Column('counters_json', sa.Text, nullable=False),
        sa.Column('software_version', sa.String(64), nullable=False),
        sa.Column('report_dir', sa.Text, nullable=False),
        sa.Column('written_at', sa.DateTime(timezone=True), nullable=False),
        sa.UniqueConstraint('bag_sha256', 'config_sha256', name='uq_runs_bag_config'))
    op.create_index('ix_runs_rig', 'runs', ['rig'])
    op.create_table(
        'predicted_criticals', _run_fk(), *_mode_columns(),
        sa.Column('rpm', sa.Float, nullable=False),
        sa.Column('frequency_hz', sa.Float, nullable=False),
        sa.Column('damping_ratio', sa.Float),
        sa.Column('amplification_factor', sa.Float),
        sa.Column('required_margin_pct', sa.Float),
        sa.Column('actual_margin_pct', sa.Float))
    op.create_table(
        'critical_comparisons', _run_fk(), *_mode_columns(),
        sa.Column('status', sa.String(32), nullable=False),
        sa.Column('predicted_rpm', sa.Float, nullable=False),
        sa.Column('predicted_af', sa.Float),
        sa.Column('measured_rpm', sa.Float),
        sa.Column('measured_af', sa.Float),
        sa.Column('error_pct', sa.Float),
        sa.Column('required_margin_pct', sa.Float),
        sa.Column('actual_margin_pct', sa.Float),
        sa.Column('margin_ok', sa.Boolean),
        sa.Column('time_within_margin_s', sa.Float))
    op.create_table(
        'measured_resonances', _run_fk(),
        sa.Column('order', sa.Float, nullable=False),
        sa.Column('rpm', sa.Float, nullable=False),
        sa.Column('frequency_hz', sa.Float, nullable=False),
        sa.Column('amplification_factor', sa.Float),
        sa.Column('channel', sa.String(64), nullable=False),
        sa.Column('method', sa.String(32), nullable=False),
        sa.Column('paired', sa.Boolean, nullable=False))
    op.create_table(
        'alarm_events', _run_fk(),
        sa.Column('t_s', sa.Float, nullable=False),
        sa.Column('source', sa.String(128), nullable=False),
        sa.Column('level', sa.String(8), nullable=False),
        sa.Column('kind', sa.String(32), nullable=False),
        sa.Column('message', sa.Text, nullable=False))
    for table in ('predicted_criticals', 'critical_comparisons', 'measured_resonances',
                  'alarm_events'):
        op.create_index(f'ix_{table}_run', table, ['run_id'])


def downgrade() -> None:
    """Drop the tables."""
    for table in ('alarm_events', 'measured_resonances', 'critical_comparisons',
                  'predicted_criticals', 'runs'):
        op.drop_table(table)
