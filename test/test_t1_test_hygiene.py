"""
The test suite's own rules, read from the source (no test is run, nothing is timed).

Test modules share code only through helper modules (``helpers``, ``ros_helpers``,
``catalog_fixtures``), never by importing one another: importing a test module
collects its tests a second time under another module and makes running one file
pull in another. A test that starts rclpy on DDS is marked ``ros``, so
``make test-fast`` (``-m "not slow and not ros"``) leaves it out.
"""
import ast
from pathlib import Path

import pytest

TEST_DIR = Path(__file__).resolve().parent
TEST_MODULES = sorted(TEST_DIR.glob('test_*.py'))
# Fixtures that put rclpy on this session's DDS domain (conftest.py, ros_helpers.py).
DDS_FIXTURES = ('dds_env', 'ros')


def imported_modules(tree):
    """Return (line, dotted module name) of every import in ``tree`` (a parsed module)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
    return found


def parse(path):
    """Return the parsed module of a test directory file."""
    return ast.parse(path.read_text(), filename=str(path))


def module_marks(tree):
    """Return the marker names of a module's ``pytestmark = ...`` assignment."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'pytestmark' for t in node.targets):
            return {n.attr for n in ast.walk(node.value)
                    if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Attribute)
                    and n.value.attr == 'mark'}
    return set()


def function_marks(function):
    """Return the marker names of a test function's ``@pytest.mark.x`` decorators."""
    marks = set()
    for decorator in function.decorator_list:
        target = decorator.func if isinstance(decorator, ast.Call) else decorator
        if isinstance(target, ast.Attribute) and isinstance(target.value, ast.Attribute) \
                and target.value.attr == 'mark':
            marks.add(target.attr)
    return marks


def starts_rclpy(function, dds_fixtures):
    """Tell whether ``function`` calls ``rclpy.init`` or asks for one of ``dds_fixtures``."""
    if {a.arg for a in function.args.args} & dds_fixtures:
        return True
    return any(isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
               and n.func.attr == 'init' and isinstance(n.func.value, ast.Name)
               and n.func.value.id == 'rclpy' for n in ast.walk(function))


@pytest.mark.parametrize('path', TEST_MODULES, ids=lambda p: p.name)
def test_no_test_module_imports_another(path):
    """Shared code lives in helper modules; no test module imports a test_* module."""
    wrong = [f'{path.name}:{line}: imports {name}' for line, name in imported_modules(parse(path))
             if name.split('.')[0].startswith('test_')]
    assert not wrong, 'move the shared code into test/helpers.py or test/ros_helpers.py: ' + \
        '; '.join(wrong)


@pytest.mark.parametrize('path', TEST_MODULES, ids=lambda p: p.name)
def test_a_test_on_dds_is_marked_ros(path):
    """
    A test that starts rclpy is marked ros (by decorator or by the module's ``pytestmark``).

    It starts rclpy when it calls ``rclpy.init``, asks for ``dds_env`` or ``ros``, or asks
    for a fixture of its module that does; a module importing ros_helpers is all ros.
    """
    tree = parse(path)
    if 'ros' in module_marks(tree):
        return
    assert not any(name.split('.')[0] == 'ros_helpers' for _, name in imported_modules(tree)), \
        f'{path.name} imports ros_helpers: add pytestmark = pytest.mark.ros'
    functions = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    on_dds = set(DDS_FIXTURES)
    for function in functions:  # fixtures are defined before use, so one pass in order
        if not function.name.startswith('test_') and starts_rclpy(function, on_dds):
            on_dds.add(function.name)
    wrong = [f'{path.name}:{f.lineno}: {f.name}' for f in functions
             if f.name.startswith('test_') and starts_rclpy(f, on_dds)
             and 'ros' not in function_marks(f)]
    assert not wrong, f'mark these @pytest.mark.ros: {"; ".join(wrong)}'
