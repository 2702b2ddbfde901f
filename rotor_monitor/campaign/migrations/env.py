"""
Alembic environment of the run catalog.

The connection is the one :func:`rotor_monitor.campaign.catalog.upgrade` passes in
``config.attributes['connection']``; from the ``alembic`` command line it is
opened from ``-x catalog=PATH_OR_URL`` (default the user's catalog).
"""
from alembic import context
from rotor_monitor.campaign.catalog import make_engine
from rotor_monitor.campaign.catalog_schema import metadata


def run_migrations(connection):
    """Run the migrations on an open connection (inside its transaction)."""
    context.configure(connection=connection, target_metadata=metadata,
                      render_as_batch=connection.dialect.name == 'sqlite')
    with context.begin_transaction():
        context.run_migrations()


connection = context.config.attributes.get('connection')
if connection is not None:
    run_migrations(connection)
else:
    engine = make_engine(context.get_x_argument(as_dictionary=True).get('catalog', ''))
    try:
        with engine.begin() as own:
            run_migrations(own)
    finally:
        engine.dispose()
