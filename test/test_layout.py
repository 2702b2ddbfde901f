"""The house: README diagram names the folders, no oversized module, no global state set."""
from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'rotor_monitor'
MAX_LINES = 500   # issue 16: a module a maintainer can read in one sitting


def _subpackages() -> set[str]:
    return {p.name for p in PACKAGE.iterdir() if (p / '__init__.py').is_file()}


def _diagram() -> str:
    text = (ROOT / 'README.md').read_text()
    section = text.split('## Layout', 1)[1].split('\n## ', 1)[0]
    return re.search(r'```\n(.*?)```', section, re.S).group(1)


def test_readme_diagram_names_every_folder_and_only_those():
    """Each rotor_monitor subpackage is drawn once in the README, and nothing that is not one."""
    drawn = set(re.findall(r'(?:^|\s)([a-z_]+)/\s', _diagram()))
    top = {'rotor_model', 'rotor_monitor', 'rotor_monitor_msgs', 'config', 'launch', 'test',
           'bench', 'docs'}
    assert drawn - top == _subpackages() | {'commands'}   # rotor_model/commands/ too
    assert (ROOT / 'rotor_model' / 'commands' / '__init__.py').is_file()


def test_no_module_of_rotor_monitor_is_over_the_size_limit():
    """Every rotor_monitor module fits the ~500-line limit of issue 16."""
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines())
             for p in PACKAGE.rglob('*.py')}
    over = {path: n for path, n in sorted(sizes.items()) if n > MAX_LINES}
    assert not over, f'modules over {MAX_LINES} lines: {over}'


def test_library_code_never_switches_the_matplotlib_backend():
    """No module calls matplotlib.use: the CLIs set MPLBACKEND, a library user keeps theirs."""
    calls = [f'{p.relative_to(ROOT)}:{n}' for top in ('rotor_model', 'rotor_monitor')
             for p in sorted((ROOT / top).rglob('*.py'))
             for n, line in enumerate(p.read_text().splitlines(), 1)
             if re.search(r'\bmatplotlib\.use\(|\bplt\.switch_backend\(', line)]
    assert not calls, f'backend switched at: {calls}'
