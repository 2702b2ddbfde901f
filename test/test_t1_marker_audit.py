"""
The marker audit plugin (test/marker_audit.py) on a small suite of its own, in a child pytest.

Nothing is timed: a negative limit puts every test over it, so the listing shows which tests
the audit considers (the unmarked ones) without depending on how fast this machine is.
"""
import os
from pathlib import Path
import subprocess
import sys
import textwrap

import pytest

TEST_DIR = Path(__file__).resolve().parent

SUITE = textwrap.dedent("""
    import pytest

    def test_quick():
        pass

    @pytest.mark.slow
    def test_marked_slow():
        pass

    @pytest.mark.ros
    def test_marked_ros():
        pass
""")


def audit(tmp_path, *options):
    """Run the audit over SUITE in a child pytest; return its stdout."""
    (tmp_path / 'test_suite.py').write_text(SUITE)
    env = dict(os.environ, PYTHONPATH=str(TEST_DIR))
    done = subprocess.run(
        [sys.executable, '-m', 'pytest', '-q', '-p', 'marker_audit', '-p', 'no:cacheprovider',
         '-W', 'ignore::pytest.PytestUnknownMarkWarning', '--rootdir', str(tmp_path),
         str(tmp_path / 'test_suite.py'), *options],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


@pytest.mark.slow  # a child pytest: ~2 s of interpreter start-up
def test_audit_lists_only_unmarked_tests_over_the_limit(tmp_path):
    """Over a limit of -1 s only the test without slow/ros is listed; with 1e6 s none."""
    out = audit(tmp_path, '--marker-audit-limit', '-1')
    listed = [line for line in out.splitlines() if ' s cpu ' in line]
    assert len(listed) == 1 and listed[0].endswith('test_suite.py::test_quick'), out
    assert '1 of 3 tests over the limit' in out, out
    out = audit(tmp_path, '--marker-audit-limit', '1e6')
    assert '0 of 3 tests over the limit' in out, out
