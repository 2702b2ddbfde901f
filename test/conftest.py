"""
Keep DDS on this host for every test: shared memory only, a random domain.

The variables are set when pytest imports this file, before any test module
imports rclpy, because the middleware reads them once at start-up.
"""
import os
import random

import pytest

DDS_ENV = {
    'FASTDDS_BUILTIN_TRANSPORTS': 'SHM',
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
    'ROS_DOMAIN_ID': str(random.SystemRandom().randint(1, 100)),
    'TELEMETRY_ENABLED': 'false',
    'RERUN_TELEMETRY_ENABLED': 'false',
    'MPLBACKEND': 'Agg',
}
os.environ.update(DDS_ENV)


@pytest.fixture(scope='session')
def dds_env():
    """Return the DDS environment of this session (also exported to child processes)."""
    os.environ.update(DDS_ENV)
    return dict(DDS_ENV)
