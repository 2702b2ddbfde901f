r"""
Alembic migrations of the run catalog (:mod:`rotor_monitor.campaign.catalog`).

:func:`alembic_config` points Alembic at this package (``env.py``,
``versions/``); :func:`rotor_monitor.campaign.catalog.upgrade` runs it on an open
connection. From a shell::

    alembic -c $(python -c 'import rotor_monitor.campaign.migrations as m; print(m.INI)') \\
        -x catalog=PATH_OR_URL upgrade head
"""
from pathlib import Path

from alembic.config import Config

HERE = Path(__file__).resolve().parent
INI = str(HERE / 'alembic.ini')


def alembic_config() -> Config:
    """Return the Alembic Config of the catalog migrations (script location: this package)."""
    config = Config(INI)
    config.set_main_option('script_location', str(HERE))
    return config
