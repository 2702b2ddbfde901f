"""
MkDocs hook: the docs' reference pages, generated from the code at build time.

Nothing here is copied by hand, so a reference page cannot drift from the code:

* ``<!-- generated: config-schema -->`` in a page becomes the rig config reference,
  rendered from ``RigConfig.model_json_schema()`` (one table per model, with the SI
  unit each quantity field converts to).
* ``<!-- generated: cli -->`` becomes the help of every subcommand of the
  console scripts that have a ``COMMANDS`` table (``rotor-model``, ``rotor-monitor``),
  built with the CLIs' own argparse parsers.
* ``<!-- generated: topics -->`` becomes the topic table: every
  ``create_publisher`` / ``create_subscription`` call in ``rotor_monitor`` read with
  :mod:`ast` (also inside loops over literal tuples: topic constant, QoS profile, node
  module), the types of ``messages.TOPIC_TYPES``, then the ``rotor_monitor.ros.messages``
  contract docstring and every ``*_msgs/msg/*.msg`` interface file.
* ``<!-- generated: node-parameters -->`` becomes one table per ROS node: the
  ``declare_parameter`` calls of each ``*_node`` module, or the parameter table they
  are declared from (``PARAMETERS``, also when imported from another module).
* ``api/<module>.md`` pages (mkdocstrings ``:::`` directives) for every module of
  ``rotor_model`` and every module of ``rotor_monitor`` that imports without ROS
  (decided statically from the import graph; griffe reads sources without importing).
* The nav's "Topics" section lists every ``docs/*.md`` page present at build time
  that the fixed nav does not name, so pages added later never fail ``--strict``.

Run by ``mkdocs build`` (``hooks:`` in mkdocs.yml). The ROS parts are parsed, never
imported; the CLI page imports the command modules (as ``rotor-monitor --help`` does).
"""
from __future__ import annotations

import argparse
import ast
import functools
import importlib
import importlib.metadata
import inspect
import json
import operator
import os
from pathlib import Path
import re
import typing
from typing import Any, Callable, Iterator

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ('rotor_model', 'rotor_monitor')
# Imports that need a ROS install (rclpy and the message packages).
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'sensor_msgs', 'std_msgs', 'diagnostic_msgs',
                'rosgraph_msgs', 'builtin_interfaces', 'launch', 'launch_ros'}
MARKER = re.compile(r'^<!-- generated: ([a-z-]+) -->$', re.MULTILINE)
HELP_COLUMNS = '96'  # argparse wraps help text to $COLUMNS

# The fixed part of the nav; "Topics" (every other page) and "API" are added.
NAV_HEAD = [
    {'Home': 'index.md'},
    {'Quick start': 'quickstart.md'},
    {'Tutorial: a new rig to a replay report': 'tutorial.md'},
    {'Physics': 'physics.md'},
    {'Validation': 'validation.md'},
    {'Benchmarks': 'benchmarks.md'},
    {'Rig data, simulator, demo, replay': 'ingest-simulate-replay.md'},
    {'Multi-host test cells': 'multi-host.md'},
]
# Files of the repository root shown as pages: (file, page, title, wrap in a text block).
PROJECT_FILES = (('CHANGELOG.md', 'changelog.md', 'Changelog', False),
                 ('LICENSE', 'license.md', 'Licence (Apache-2.0)', True))
NAV_REFERENCE = [
    {'Rig config': 'config-reference.md'},
    {'Command line': 'cli.md'},
    {'ROS topics and parameters': 'ros-contract.md'},
]


# -- helpers -------------------------------------------------------------------------

def _module_files(package: str) -> Iterator[tuple[str, Path]]:
    """Yield (dotted module name, file) of every public module of ``package``, sorted."""
    base = ROOT / package
    for path in sorted(base.rglob('*.py')):
        rel = path.relative_to(ROOT).with_suffix('')
        parts = list(rel.parts)
        if parts[-1] == '__init__':
            parts = parts[:-1]
        if any(p.startswith('_') for p in parts) or 'migrations' in '/'.join(parts):
            continue
        yield '.'.join(parts), path


def _module_file(module: str) -> Path | None:
    """Return the source file of a dotted module name of this repository, or None."""
    rel = Path(*module.split('.'))
    for candidate in (ROOT / rel.with_suffix('.py'), ROOT / rel / '__init__.py'):
        if candidate.is_file():
            return candidate
    return None


def _top_level_imports(tree: ast.Module, module: str) -> set[str]:
    """Return the modules imported at module level (not inside functions) of a parsed file."""
    found = set()
    for node in tree.body:
        nodes = [node]
        if isinstance(node, (ast.If, ast.Try)):
            nodes = list(ast.walk(node))
        for item in nodes:
            if isinstance(item, ast.Import):
                found.update(alias.name for alias in item.names)
            elif isinstance(item, ast.ImportFrom):
                if item.level:
                    base = module.rsplit('.', item.level)[0]
                    name = f'{base}.{item.module}' if item.module else base
                else:
                    name = item.module or ''
                found.add(name)
                found.update(f'{name}.{alias.name}' for alias in item.names)
    return found


def offline_modules(package: str) -> list[str]:
    """
    Return the modules of ``package`` that import without ROS, by reading the import graph.

    A module is a ROS module when it imports a ROS package at module level, or a
    module of this repository that is one.
    """
    imports = {}
    for name, path in _module_files(package):
        imports[name] = _top_level_imports(ast.parse(path.read_text()), name)
    ros: set[str] = set()
    changed = True
    while changed:
        changed = False
        for name, used in imports.items():
            if name in ros:
                continue
            if any(u.split('.')[0] in ROS_PACKAGES or u in ros for u in used):
                ros.add(name)
                changed = True
    return [name for name in imports if name not in ros]


_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.Pow: operator.pow, ast.LShift: operator.lshift,
        ast.USub: operator.neg}


def _value(node: ast.AST) -> Any:
    """Return a literal (or constant arithmetic such as ``1 << 20``), else the source text."""
    try:
        return ast.literal_eval(node)
    except ValueError:
        pass
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        left, right = _value(node.left), _value(node.right)
        if isinstance(left, (int, float)) and isinstance(right, (int, float)):
            return _OPS[type(node.op)](left, right)
    if isinstance(node, (ast.Tuple, ast.List)):
        return tuple(_value(e) for e in node.elts)
    return _Source(ast.unparse(node))


class _Source(str):
    """Source text of an expression that is not a literal (shown as code, not as a value)."""


def _show(value: Any) -> str:
    """Render a parameter default or range as Markdown code."""
    if isinstance(value, _Source):
        text = value
        if text.startswith('Parameter.Type.'):
            text = text.removeprefix('Parameter.Type.').lower().replace('_', ' ') + ' (empty)'
            return text
        return f'`{text}`'
    if isinstance(value, str):
        return f"`'{value}'`"
    if isinstance(value, bool):
        return f'`{str(value).lower()}`'
    if isinstance(value, (list, tuple)):
        return '`[' + ', '.join(str(v) for v in value) + ']`'
    return f'`{value!r}`'


def _cell(text: str) -> str:
    """Make text safe inside a Markdown table cell."""
    return ' '.join(str(text).split()).replace('|', '\\|')


def _prose(text: str) -> str:
    """Make a docstring line plain Markdown: ``N*s/m`` is a unit, not emphasis."""
    return ' '.join(text.split()).replace('*', '\\*').replace('``', '`')


# -- config reference ----------------------------------------------------------------

def _field_unit(annotation: Any) -> str:
    """Return the SI unit a config field's quantity validator converts to, or ''."""
    for arg in typing.get_args(annotation) or ():
        unit = _field_unit(arg)
        if unit:
            return unit
    for meta in getattr(annotation, '__metadata__', ()):
        func = getattr(meta, 'func', None)
        if func is not None and func.__qualname__.startswith('_quantity.'):
            return inspect.getclosurevars(func).nonlocals.get('unit', '')
    return ''


def _schema_type(prop: dict) -> str:
    """Render a JSON-schema property type: ``number``, ``list of [Shaft](#shaft)`` ..."""
    if '$ref' in prop:
        name = prop['$ref'].rsplit('/', 1)[1]
        return f'[{name}](#{name.lower()})'
    if 'anyOf' in prop:
        kinds = [_schema_type(p) for p in prop['anyOf'] if p.get('type') != 'null']
        return ' or '.join(kinds)
    if 'enum' in prop:
        return ' \\| '.join(f'`{v}`' for v in prop['enum'])
    if 'const' in prop:
        return f"`{prop['const']}`"
    kind = prop.get('type', 'any')
    if kind == 'array':
        item = prop.get('items', {})
        if 'prefixItems' in prop:
            return 'list of ' + ', '.join(_schema_type(p) for p in prop['prefixItems'])
        return f'list of {_schema_type(item)}' if item else 'list'
    if kind == 'object' and isinstance(prop.get('additionalProperties'), dict):
        return f"map of name → {_schema_type(prop['additionalProperties'])}"
    return kind


def _schema_limits(prop: dict) -> str:
    """Render the bounds of a property (and of its non-null alternative)."""
    parts = []
    for p in [prop] + prop.get('anyOf', []):
        for key, sign in (('exclusiveMinimum', '>'), ('gt', '>'), ('minimum', '≥'),
                          ('ge', '≥'), ('exclusiveMaximum', '<'), ('lt', '<'),
                          ('maximum', '≤'), ('le', '≤')):
            if key in p:
                parts.append(f'{sign} {p[key]:g}')
        if 'minLength' in p:
            parts.append(f"length ≥ {p['minLength']}")
        if 'minItems' in p:
            parts.append(f"≥ {p['minItems']} entries")
        if 'pattern' in p:
            parts.append(f"matches `{p['pattern']}`")
    return ', '.join(parts)


def config_reference() -> str:
    """Return the rig config reference: a table per pydantic model of rotor_model.config."""
    config = importlib.import_module('rotor_model.config')
    root = config.RigConfig
    schema = root.model_json_schema()
    models = {schema['title']: schema, **schema['$defs']}
    out = []
    for name, model in models.items():
        cls = getattr(config, name, None)
        fields = getattr(cls, 'model_fields', {})
        out += [f'### {name}', '']
        if model.get('description'):
            out += [_prose(model['description']), '']
        out += ['| key | type | SI unit | required / default | allowed |',
                '|---|---|---|---|---|']
        required = set(model.get('required', ()))
        for key, prop in model.get('properties', {}).items():
            field = fields.get(key)
            unit = _field_unit(field.annotation) if field is not None else ''
            if field is not None and not unit:
                unit = next((_field_unit(m) for m in field.metadata if _field_unit(m)), '')
            need = '**required**' if key in required else (
                f"`{json.dumps(prop['default'])}`" if prop.get('default') is not None
                else 'optional')
            out.append(f'| `{key}` | {_cell(_schema_type(prop))} | {f"`{unit}`" if unit else ""}'
                       f' | {need} | {_cell(_schema_limits(prop))} |')
        out.append('')
    return '\n'.join(out)


# -- CLI reference -------------------------------------------------------------------

def _console_scripts() -> list[tuple[str, str]]:
    """Return (script, 'module:function') of this project's console scripts."""
    scripts = []
    for ep in importlib.metadata.entry_points(group='console_scripts'):
        if ep.value.split('.')[0] in PACKAGES:
            scripts.append((ep.name, ep.value))
    return sorted(set(scripts))


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """Return the subcommand parsers of ``parser`` by name."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def cli_reference() -> str:
    """Return the help of every subcommand of the project's console scripts."""
    from rotor_model.cli import build_parser
    os.environ['COLUMNS'] = HELP_COLUMNS
    out = []
    nodes = []
    for script, target in _console_scripts():
        name = target.split(':')[0]
        # Only modules with a COMMANDS table are imported; the node modules need ROS.
        if 'COMMANDS' not in _tuple_constants(_module_file(name)):
            nodes.append((script, target))
            continue
        module = importlib.import_module(name)
        commands = module.COMMANDS
        doc = (module.__doc__ or '').strip().splitlines()
        parser = build_parser(script, None, commands)
        subs = _subparsers(parser)
        out += [f'## `{script}`', '', f'Module `{target.split(":")[0]}`: '
                + (doc[0].strip('. ') if doc else '') + '.', '',
                '| command | what |', '|---|---|']
        out += [f'| [`{script} {name}`](#{script}-{name}) | '
                f'{_cell(_prose(sub.description or ""))} |' for name, sub in subs.items()]
        out += ['', '```text', parser.format_help().rstrip(), '```', '']
        for name, sub in subs.items():
            out += [f'### `{script} {name}` {{#{script}-{name}}}', '',
                    '```text', sub.format_help().rstrip(), '```', '']
    if nodes:
        out += ['## ROS nodes', '', 'Console scripts that start one ROS node; their parameters '
                'are in [ROS topics and parameters](ros-contract.md#node-parameters).', '',
                '| script | entry point |', '|---|---|']
        out += [f'| `{script}` | `{target}` |' for script, target in nodes]
        out.append('')
    return '\n'.join(out)


# -- ROS contract --------------------------------------------------------------------

def _name_of(node: ast.AST) -> str:
    """Return the last name of ``x`` or ``a.b.x`` expressions, else ''."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    return ''


def _constants(path: Path, prefix: str) -> dict[str, str]:
    """Return the module-level string constants of a file whose names start with prefix."""
    found = {}
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
            for target in node.targets:
                if isinstance(target, ast.Name) and target.id.startswith(prefix):
                    found[target.id] = node.value.value
    return found


def _loop_bindings(call: ast.Call, parents: dict) -> list[dict[str, ast.AST]]:
    """
    Return the variable bindings under which ``call`` runs.

    One binding per element of each enclosing ``for`` / comprehension over a literal
    tuple (``for topic, qos in ((A, B), ...)``); one empty binding outside such loops.
    """
    bindings = [{}]
    node = call
    while node in parents:
        node = parents[node]
        loops = [node] if isinstance(node, ast.For) else \
            list(node.generators) if isinstance(node, (ast.GeneratorExp, ast.ListComp)) else []
        for loop in loops:
            if not isinstance(loop.iter, (ast.Tuple, ast.List)):
                continue
            names = [loop.target] if isinstance(loop.target, ast.Name) else \
                list(getattr(loop.target, 'elts', []))
            rows = []
            for element in loop.iter.elts:
                values = [element] if len(names) == 1 else list(getattr(element, 'elts', []))
                rows.append({n.id: v for n, v in zip(names, values) if isinstance(n, ast.Name)})
            bindings = [{**b, **r} for b in bindings for r in rows]
    return bindings


def _endpoints() -> list[dict[str, str]]:
    """Return every create_publisher/create_subscription call of rotor_monitor, parsed."""
    found = []
    for module, path in _module_files('rotor_monitor'):
        tree = ast.parse(path.read_text())
        parents = {child: parent for parent in ast.walk(tree)
                   for child in ast.iter_child_nodes(parent)}
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Call)
                    and _name_of(node.func) in ('create_publisher', 'create_subscription')
                    and len(node.args) >= 2):
                continue
            for env in _loop_bindings(node, parents):
                def bound(arg: ast.AST) -> ast.AST:
                    return env.get(arg.id, arg) if isinstance(arg, ast.Name) else arg
                args = [bound(a) for a in node.args]
                qos = next((_name_of(a) for a in args[2:] if _name_of(a).endswith('_QOS')), '')
                depth = next((a.value for a in args[2:] if isinstance(a, ast.Constant)), None)
                found.append({'module': module,
                              'topic': _name_of(args[1]) or _value(args[1]),
                              'kind': 'pub' if _name_of(node.func) == 'create_publisher'
                              else 'sub',
                              'qos': qos or (f'depth {depth}' if depth is not None else '')})
    return found


def _qos_text(name: str) -> str:
    """Describe a QoS profile of rotor_monitor.ros.messages (needs rclpy), else its name."""
    try:
        profile = getattr(importlib.import_module('rotor_monitor.ros.messages'), name)
    except (ImportError, AttributeError):
        return f'`{name}`'
    return (f'`{name}` {profile.reliability.name.lower()}, '
            f'{profile.durability.name.lower()}, depth {profile.depth}')


def topic_reference() -> str:
    """Return the topic table (from the nodes' code) and the messages.py contract docstring."""
    messages_path = _module_file('rotor_monitor.ros.messages')
    topics = _constants(messages_path, 'TOPIC_')
    endpoints = _endpoints()
    types = getattr(importlib.import_module('rotor_monitor.ros.messages'), 'TOPIC_TYPES', {})
    out = ['| topic (constant) | message type | QoS | published by | subscribed by |',
           '|---|---|---|---|---|']
    for constant, topic in topics.items():
        uses = [e for e in endpoints if e['topic'] == constant]
        qos = sorted({e['qos'] for e in uses if e['qos']})
        pubs = sorted({e['module'].rsplit('.', 1)[1] for e in uses if e['kind'] == 'pub'})
        subs = sorted({e['module'].rsplit('.', 1)[1] for e in uses if e['kind'] == 'sub'})
        out.append(f'| `{topic}`<br>`{constant}` | `{types.get(topic, "")}` | '
                   f'{"<br>".join(_qos_text(q) if q.endswith("_QOS") else q for q in qos)} | '
                   f'{", ".join(pubs)} | {", ".join(subs)} |')
    doc = ast.get_docstring(ast.parse(messages_path.read_text())) or ''
    out += ['', '### The contract (`rotor_monitor/ros/messages.py`)', '',
            '```text', doc.strip(), '```', '']
    for msg in sorted(ROOT.glob('*_msgs/msg/*.msg')):
        out += [f'### `{msg.parent.parent.name}/msg/{msg.stem}`', '', '```text',
                msg.read_text().rstrip(), '```', '']
    # The wire tables' columns and keys (not CODEC_MODULES, a tuple of module names).
    columns = {k: v for k, v in _tuple_constants(messages_path).items()
               if k.endswith(('_COLUMNS', '_KEYS'))}
    if columns:
        out += ['| table constant | columns / keys |', '|---|---|']
        out += [f'| `{k}` | {", ".join(f"`{c}`" for c in v)} |' for k, v in columns.items()]
        out.append('')
    return '\n'.join(out)


def _tuple_constants(path: Path) -> dict[str, tuple]:
    """Return the module-level tuples of strings (column lists) of a file."""
    found = {}
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Tuple):
            value = _value(node.value)
            if value and all(isinstance(v, str) and not isinstance(v, _Source) for v in value):
                found.update({t.id: value for t in node.targets if isinstance(t, ast.Name)})
    return found


def _descriptor(call: ast.AST) -> tuple[str, str]:
    """Return (description, range) of a ParameterDescriptor(...) call expression."""
    if not isinstance(call, ast.Call):
        return '', ''
    text, bounds = '', ''
    for kw in call.keywords:
        if kw.arg == 'description':
            text = _value(kw.value)
        elif kw.arg in ('floating_point_range', 'integer_range'):
            args = [a for n in ast.walk(kw.value) if isinstance(n, ast.Call)
                    for a in list(n.args) + [k.value for k in n.keywords
                                             if k.arg in ('from_value', 'to_value')]]
            values = [_value(a) for a in args if not isinstance(_value(a), _Source)]
            if len(values) >= 2:
                bounds = f'{_num(values[0])} … {_num(values[1])}'
    return text, bounds


def _table_rows(path: Path, name: str) -> list[tuple[str, Any, str, str]]:
    """Return (name, default, description, range) rows of a module-level parameter table."""
    for node in ast.parse(path.read_text()).body:
        if not (isinstance(node, ast.Assign)
                and any(isinstance(t, ast.Name) and t.id == name for t in node.targets)):
            continue
        rows = []
        if isinstance(node.value, ast.Dict):
            for key, entry in zip(node.value.keys, node.value.values):
                parts = [_value(e) for e in entry.elts]
                rows.append((_value(key), *parts[:2], _range(parts[2:])))
        elif isinstance(node.value, (ast.Tuple, ast.List)):
            for entry in node.value.elts:
                parts = [_value(e) for e in entry.elts]
                rows.append((parts[0], parts[1], parts[2] if len(parts) > 2 else '',
                             _range(parts[3:])))
        return rows
    return []


def _num(x: Any) -> str:
    """Render a range bound: integers exactly, floats in %g."""
    return str(x) if isinstance(x, int) else f'{x:g}'


def _range(rest: list) -> str:
    """Render an optional (low, high) table entry."""
    if rest and isinstance(rest[0], tuple) and len(rest[0]) == 2:
        return f'{_num(rest[0][0])} … {_num(rest[0][1])}'
    return ''


def node_parameters(module: str, path: Path) -> list[tuple[str, Any, str, str]]:
    """
    Return a node module's parameters (name, default, description, range), read with ast.

    Literal ``declare_parameter('name', default, ParameterDescriptor(...))`` calls are read
    directly; a call inside a loop over a table (``for ... in PARAMETERS``) reads that table,
    in this module or in the module it is imported from.
    """
    tree = ast.parse(path.read_text())
    rows = []
    looped = set()  # names of loop variables passed to declare_parameter as the name
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and _name_of(node.func) == 'declare_parameter'
                and node.args):
            continue
        if isinstance(node.args[0], ast.Constant):
            text, bounds = _descriptor(node.args[2] if len(node.args) > 2 else None)
            rows.append((node.args[0].value, _value(node.args[1]) if len(node.args) > 1
                         else None, text, bounds))
        elif isinstance(node.args[0], ast.Name):
            looped.add(node.args[0].id)
    tables = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.For, ast.comprehension)) and looped & {
                n.id for n in ast.walk(node.target) if isinstance(n, ast.Name)}:
            iterable = node.iter
            while isinstance(iterable, ast.Call):  # PARAMETERS.items(), enumerate(...)
                iterable = iterable.func.value if isinstance(iterable.func, ast.Attribute) \
                    else iterable.args[0]
            if isinstance(iterable, ast.Name):
                tables.add(iterable.id)
    for table in sorted(tables):
        source = path
        for node in tree.body:
            if isinstance(node, ast.ImportFrom) and any(a.name == table for a in node.names):
                source = _module_file(node.module) or path
        rows += _table_rows(source, table)
    return rows


def parameters_reference() -> str:
    """Return one parameter table per ROS node module of rotor_monitor."""
    out = []
    for module, path in _module_files('rotor_monitor'):
        if not module.endswith('_node'):
            continue
        rows = node_parameters(module, path)
        name = module.rsplit('.', 1)[1]
        doc = (ast.get_docstring(ast.parse(path.read_text())) or '').split('\n\n')[0]
        out += [f'### {name}', '', f'`{module}`: {" ".join(doc.split())}', '',
                '| parameter | default | range | meaning |', '|---|---|---|---|']
        out += [f'| `{n}` | {_show(d)} | {b} | {_cell(_prose(t))} |' for n, d, t, b in rows]
        out.append('')
    return '\n'.join(out)


GENERATORS: dict[str, Callable[[], str]] = {
    'config-schema': config_reference,
    'cli': cli_reference,
    'topics': topic_reference,
    'node-parameters': parameters_reference,
}


# -- API pages and nav ---------------------------------------------------------------

@functools.cache
def api_modules() -> dict[str, list[str]]:
    """
    Return the documented modules per package: rotor_model and offline rotor_monitor.

    The command modules (``rotor_model.commands``) are left to the CLI reference.
    """
    return {package: [m for m in offline_modules(package) if '.commands' not in m]
            for package in PACKAGES}


def _api_page(module: str) -> str:
    """Return the Markdown of one module's API page."""
    return f'# `{module}`\n\n::: {module}\n'


def _title(path: Path) -> str:
    """Return the first Markdown heading of a page, else its file name."""
    for line in path.read_text().splitlines():
        if line.startswith('# '):
            return line[2:].replace('`', '').strip()
    return path.stem


def _named(nav: list) -> set[str]:
    """Return every page file named in a nav structure."""
    found = set()
    for entry in nav:
        value = entry if isinstance(entry, str) else next(iter(entry.values()))
        found |= _named(value) if isinstance(value, list) else {value}
    return found


def on_config(config):
    """Build the nav: the fixed pages, Topics (every other page present), reference, API."""
    docs = Path(config['docs_dir'])
    fixed = _named(NAV_HEAD + NAV_REFERENCE)
    topics = [{_title(p): p.name} for p in sorted(docs.glob('*.md')) if p.name not in fixed]
    api = [{'Overview': 'api/index.md'}]
    for package, modules in api_modules().items():
        api.append({package: [{m.split('.', 1)[1] if '.' in m else m: f'api/{m}.md'}
                              for m in modules]})
    project = [{title: page} for name, page, title, _ in PROJECT_FILES if (ROOT / name).is_file()]
    config['nav'] = NAV_HEAD + [{'Topics': topics}] + [{'Reference': NAV_REFERENCE}] + \
        [{'API': api}] + project
    return config


def _project_page(name: str, title: str, wrap: bool) -> str:
    """Return the page of a repository-root file (LICENSE as text, CHANGELOG as Markdown)."""
    text = (ROOT / name).read_text()
    if wrap:
        return f'# {title}\n\n```text\n{text.rstrip()}\n```\n'
    return text


def project_files() -> str:
    """Return links to the LICENSE and CHANGELOG pages that exist."""
    links = [f'[{title}]({page})' for name, page, title, _ in PROJECT_FILES
             if (ROOT / name).is_file()]
    return ('Project: ' + ' · '.join(links) + '.\n') if links else ''


def on_files(files: Files, config) -> Files:
    """Add the generated API pages (one per documented module)."""
    for modules in api_modules().values():
        for module in modules:
            files.append(File.generated(config, f'api/{module}.md', content=_api_page(module)))
    for name, page, title, wrap in PROJECT_FILES:
        if (ROOT / name).is_file():
            files.append(File.generated(config, page, content=_project_page(name, title, wrap)))
    return files


ROLE = re.compile(r':(?:class|func|meth|mod|data|attr|exc|obj|const):(?=<code)')


def on_page_content(html: str, page, config, files) -> str:
    """Drop the Sphinx roles (``:class:``) docstrings carry; the code name stays."""
    if page.file.src_uri.startswith('api/'):
        html = ROLE.sub('', html).replace('::</p>', ':</p>')
    return html


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Replace each ``<!-- generated: NAME -->`` marker with its generated Markdown."""
    def replace(match: re.Match) -> str:
        name = match.group(1)
        if name == 'api-index':
            return api_index()
        if name == 'project-files':
            return project_files()
        if name not in GENERATORS:
            raise ValueError(f'{page.file.src_uri}: unknown generated section {name!r}; '
                             f'known: {", ".join(sorted(GENERATORS))}, api-index, project-files')
        return GENERATORS[name]()
    return MARKER.sub(replace, markdown)


def api_index() -> str:
    """Return the API overview: every documented module with its docstring's first line."""
    out = []
    for package, modules in api_modules().items():
        out += [f'## `{package}`', '', '| module | what |', '|---|---|']
        for module in modules:
            path = _module_file(module)
            doc = (ast.get_docstring(ast.parse(path.read_text())) or '').strip()
            first = doc.split('\n\n')[0] if doc else ''
            out.append(f'| [`{module}`]({module}.md) | {_cell(_prose(first))} |')
        out.append('')
    return '\n'.join(out)
