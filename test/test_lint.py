"""Linters over the whole package: ruff (ruff.toml), ament_flake8, ament_pep257."""
import os
import subprocess
import sys

from ament_pep257.main import main as pep257_main
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = [os.path.join(ROOT, d)
         for d in ('rotor_model', 'rotor_monitor', 'launch', 'bench', 'test', 'setup.py')]


@pytest.mark.linter
@pytest.mark.slow  # ~25 s: make lint runs it
def test_flake8():
    """Every source file passes ament_flake8 (ROS 2 style)."""
    # In a fresh interpreter: flake8 forks worker processes, and a fork of this test process
    # (DDS threads, pyarrow, rclpy loaded by earlier tests) can crash in the child.
    code = ('import sys; from ament_flake8.main import main_with_errors as m; '
            'rc, errors = m(argv=sys.argv[1:]); print(len(errors)); sys.exit(rc)')
    done = subprocess.run([sys.executable, '-c', code, *PATHS], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, 'ament_flake8 found problems:\n' + done.stdout[-5000:] \
        + done.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.linter
def test_pep257():
    """Every public function, class and module has a conforming docstring."""
    rc = pep257_main(argv=PATHS)
    assert rc == 0, 'Found docstring style errors'


@pytest.mark.linter
def test_ruff():
    """Every source file passes ruff with the repository's ruff.toml (pyflakes, pycodestyle)."""
    ruff = os.path.join(os.path.dirname(sys.executable), 'ruff')
    done = subprocess.run([ruff, 'check', '--no-cache', '--output-format', 'concise', ROOT],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, 'ruff found problems:\n' + done.stdout + done.stderr
