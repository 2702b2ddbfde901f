"""
Types as a test: mypy (non-strict, mypy.ini) and no new untyped public function.

mypy runs over rotor_model and the offline rotor_monitor modules (the ones that import
without rclpy). The ratchet reads every module of both packages with ``ast``: a public
function or method (no leading underscore, not a dunder, not nested in a function) must
annotate its return and every parameter but ``self``/``cls``, unless it is listed in
``test/untyped_public_functions.txt`` (today's debt). Type one of those and delete its line;
``python test/test_types.py --update`` rewrites the list from the tree.
"""
import ast
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ALLOWLIST = os.path.join(ROOT, 'test', 'untyped_public_functions.txt')
PACKAGES = ('rotor_model', 'rotor_monitor')


def untyped_public_functions(root: str = ROOT) -> list[str]:
    """Return 'package/module.py:Qual.name' of every public function lacking annotations."""
    found = []
    for package in PACKAGES:
        for folder, dirs, files in os.walk(os.path.join(root, package)):
            dirs[:] = sorted(d for d in dirs if d not in ('__pycache__', 'migrations'))
            for name in sorted(files):
                if name.endswith('.py'):
                    path = os.path.join(folder, name)
                    found += [f'{os.path.relpath(path, root)}:{q}' for q in _untyped_in(path)]
    return found


def _untyped_in(path: str) -> list[str]:
    """Qualified names of the public, not fully annotated functions of one file."""
    with open(path, encoding='utf-8') as f:
        tree = ast.parse(f.read(), path)
    names = []

    def visit(body: list[ast.stmt], prefix: str) -> None:
        for node in body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
                visit(node.body, prefix + node.name + '.')
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if not node.name.startswith('_') and not _annotated(node, method=bool(prefix)):
                    names.append(prefix + node.name)

    visit(tree.body, '')
    return names


def _annotated(node: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> bool:
    """Whether the return and every parameter (but a method's first) carry annotations."""
    args = node.args
    params = args.posonlyargs + args.args + args.kwonlyargs
    if method and params and not any(isinstance(d, ast.Name) and d.id == 'staticmethod'
                                     for d in node.decorator_list):
        params = params[1:]
    params += [a for a in (args.vararg, args.kwarg) if a is not None]
    return node.returns is not None and all(p.annotation is not None for p in params)


def read_allowlist() -> set[str]:
    """Return the committed list of untyped public functions (comments and blanks skipped)."""
    with open(ALLOWLIST, encoding='utf-8') as f:
        return {line.strip() for line in f if line.strip() and not line.startswith('#')}


def test_untyped_function_check_sees_missing_annotations(tmp_path):
    """The ratchet flags a missing return or parameter annotation and skips private names."""
    module = tmp_path / 'rotor_model' / 'm.py'
    module.parent.mkdir()
    module.write_text('def typed(a: int, *b: int, **c: int) -> int: ...\n'
                      'def no_return(a: int): ...\n'
                      'def no_param(a) -> None: ...\n'
                      'def _private(a): ...\n'
                      'class C:\n'
                      '    def method(self, a: int) -> int: ...\n'
                      '    @staticmethod\n'
                      '    def static(a) -> int: ...\n'
                      '    def __init__(self, a): ...\n'
                      'class _Hidden:\n'
                      '    def method(self, a): ...\n')
    assert untyped_public_functions(str(tmp_path)) == [
        'rotor_model/m.py:no_return', 'rotor_model/m.py:no_param', 'rotor_model/m.py:C.static']


def test_no_new_untyped_public_function():
    """Every public function not on the allowlist is fully annotated."""
    new = sorted(set(untyped_public_functions()) - read_allowlist())
    assert not new, ('public functions without type hints (annotate them; do not add them to '
                     'test/untyped_public_functions.txt):\n' + '\n'.join(new))


def test_allowlist_has_no_stale_entries():
    """A function typed, renamed or removed leaves the allowlist, so the debt only shrinks."""
    stale = sorted(read_allowlist() - set(untyped_public_functions()))
    assert not stale, ('now typed or gone; delete these lines from '
                       'test/untyped_public_functions.txt (or run python test/test_types.py '
                       '--update):\n' + '\n'.join(stale))


@pytest.mark.slow
def test_mypy_passes():
    """Mypy (mypy.ini, non-strict) finds no error in rotor_model and rotor_monitor (nodes too)."""
    targets = list(PACKAGES)
    done = subprocess.run([sys.executable, '-m', 'mypy', '--config-file', 'mypy.ini', *targets],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-2000:]


if __name__ == '__main__' and sys.argv[1:] == ['--update']:
    with open(ALLOWLIST, 'w', encoding='utf-8') as out:
        out.write('# Public functions without full type hints (test/test_types.py); only ever\n'
                  '# delete lines: annotate the function, then remove its line here.\n')
        out.writelines(line + '\n' for line in untyped_public_functions())
