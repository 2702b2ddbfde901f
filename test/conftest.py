"""
Keep DDS on this host for every test: shared memory only, a random domain.

The variables are set when pytest imports this file, before any test module
imports rclpy, because the middleware reads them once at start-up.
"""
import atexit
import os
import random
import shutil
import tempfile

import pytest

DDS_ENV = {
    'FASTDDS_BUILTIN_TRANSPORTS': 'SHM',
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
    # A domain given by the caller (CI, a developer running suites side by side) is kept.
    'ROS_DOMAIN_ID': os.environ.get('ROS_DOMAIN_ID') or str(random.SystemRandom().randint(1, 100)),
    'TELEMETRY_ENABLED': 'false',
    'RERUN_TELEMETRY_ENABLED': 'false',
    'MPLBACKEND': 'Agg',
}
os.environ.update(DDS_ENV)
# Every replay writes its run into the default catalog (XDG data directory): tests keep theirs
# in a private folder, never in the user's campaign history.
os.environ['XDG_DATA_HOME'] = tempfile.mkdtemp(prefix='rotor_monitor_test_data_')
atexit.register(shutil.rmtree, os.environ['XDG_DATA_HOME'], ignore_errors=True)
# The same for the prediction cache (the user's cache directory): a session cache of its own,
# shared by the session's replays like a campaign's (a test of the cache points at tmp_path).
os.environ['ROTOR_MONITOR_CACHE_DIR'] = tempfile.mkdtemp(prefix='rotor_monitor_test_cache_')
atexit.register(shutil.rmtree, os.environ['ROTOR_MONITOR_CACHE_DIR'], ignore_errors=True)


@pytest.fixture(scope='session')
def dds_env():
    """Return the DDS environment of this session (also exported to child processes)."""
    os.environ.update(DDS_ENV)
    return dict(DDS_ENV)


def _register_hypothesis_profiles() -> None:
    """Fuzz profiles: ``ci`` (default) is derandomized and bounded; ``long`` is ``make fuzz``."""
    try:
        from hypothesis import HealthCheck, settings
    except ImportError:  # hypothesis is a test extra; plain imports of conftest must not need it
        return
    common = {'deadline': None, 'suppress_health_check': [HealthCheck.too_slow]}
    settings.register_profile('ci', derandomize=True, max_examples=40, **common)
    settings.register_profile('long', derandomize=False, max_examples=2000, **common)
    settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'ci'))


_register_hypothesis_profiles()
