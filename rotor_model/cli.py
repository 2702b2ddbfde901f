"""
The ``rotor-model`` command line.

Each subcommand lives in a module listed in COMMANDS; the module's
``register(subparsers)`` adds its parser and sets ``func=handler(args) -> int``.
Errors a user can fix (the :mod:`rotor_model.errors` hierarchy) print one
message and exit 2; any other exception is a bug and keeps its traceback.
``--debug`` (anywhere before ``--``) shows the traceback of user errors too.
Output files named by ``--plot`` and ``--csv`` are checked before any work.
"""
import argparse
import ast
import importlib
import importlib.util
import os
import pathlib
import sys
import traceback
from typing import Optional, Sequence

from rotor_model.errors import RotorModelError, UsageError

# Output options every rotor-model command shares: the suffixes each may end in.
FIGURE_SUFFIXES = ('.png', '.pdf', '.svg')
OUTPUT_OPTIONS = {'plot': FIGURE_SUFFIXES, 'csv': ('.csv',)}

COMMANDS = (
    'rotor_model.commands.validate',
    'rotor_model.commands.modes',
    'rotor_model.commands.campbell',
    'rotor_model.commands.critical_speeds',
    'rotor_model.commands.frf',
    'rotor_model.commands.correlate',
    'rotor_model.commands.unbalance',
    'rotor_model.commands.sweep',
    'rotor_model.commands.shapes',
    'rotor_model.commands.calibrate',
    'rotor_model.commands.engine_orders',
    'rotor_model.commands.ujoint',
    'rotor_model.commands.ujoint_stability',
)


def command_name(module: str) -> str:
    """CLI name of a command module: ``...critical_speeds`` -> ``critical-speeds``, no ``_cmd``."""
    return module.rsplit('.', 1)[1].removesuffix('_cmd').replace('_', '-')


def build_parser(prog: str, description: str, commands: Sequence[str],
                 only: Optional[str] = None) -> argparse.ArgumentParser:
    """
    Return an argparse parser with the subcommands of ``commands`` (module names).

    ``only`` names one command whose module alone is imported, so a command
    does not pay the start-up time of every other command's dependencies.
    """
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument('--debug', action='store_true',
                        help='show the traceback of every error (may also follow the command)')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in commands:
        if only is not None and command_name(name) != only:
            continue
        # Without a command (--help, a typo) only the list is shown: its one-line help is
        # read from the module's source, so the list does not import scipy and matplotlib.
        text = command_help(name) if only is None else None
        if text is None:
            importlib.import_module(name).register(sub)
        else:
            sub.add_parser(command_name(name), help=text)
    return parser


def command_help(module: str) -> str | None:
    """
    Return the literal ``help=`` of the ``add_parser`` call in ``module``'s source, unimported.

    None when the module cannot be found that way or its help is not a plain
    string literal (the caller then imports it).
    """
    top, *parts = module.split('.')
    spec = importlib.util.find_spec(top)
    if spec is None or not spec.submodule_search_locations:
        return None
    path = pathlib.Path(spec.submodule_search_locations[0], *parts).with_suffix('.py')
    try:
        tree = ast.parse(path.read_text(encoding='utf-8'))
    except (OSError, SyntaxError, ValueError):
        return None
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'attr', '') == 'add_parser':
            help_node = next((k.value for k in node.keywords if k.arg == 'help'), None)
            if isinstance(help_node, ast.Constant) and isinstance(help_node.value, str):
                return help_node.value
            return None
    return None


def check_output_file(path: str, option: str, suffixes: tuple[str, ...]) -> None:
    """
    Refuse, before any work, an output ``path`` that cannot become a file.

    The suffix must be one of ``suffixes``; a directory, a device or a path
    in a folder that does not exist or cannot be written (``/proc/...``) is
    refused. A new file is created and removed to prove it can be written.
    Raises :class:`UsageError` naming ``option``.
    """
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in suffixes:
        raise UsageError(f'{option}: {path!r} has suffix {suffix or "(none)"!r}; allowed: '
                         f'{", ".join(suffixes)}')
    if os.path.isdir(path):
        raise UsageError(f'{option}: {path!r} is a directory; give a file name in it, '
                         f'e.g. {os.path.join(path, "out" + suffixes[0])!r}')
    if os.path.exists(path):
        if not os.path.isfile(path) or not os.access(path, os.W_OK):
            raise UsageError(f'{option}: {path!r} exists and is not a writable regular file')
        return
    try:
        with open(path, 'x'):
            pass
        os.remove(path)
    except OSError as err:
        raise UsageError(f'{option}: cannot create {path!r} ({err.strerror}); give a file in '
                         'a folder you can write') from None


def check_outputs(args: argparse.Namespace, options: dict[str, tuple[str, ...]]) -> None:
    """Check every output file option of ``options`` {dest: suffixes} set in ``args``."""
    for dest, suffixes in options.items():
        path = getattr(args, dest, None)
        if isinstance(path, str):
            check_output_file(path, '--' + dest.replace('_', '-'), suffixes)


def run(prog: str, description: str, commands: Sequence[str],
        argv: Optional[Sequence[str]] = None,
        errors: tuple[type[BaseException], ...] = (RotorModelError,),
        outputs: Optional[dict[str, tuple[str, ...]]] = None) -> int:
    """
    Parse ``argv``, run the chosen subcommand and return the exit status.

    Exceptions of the types in ``errors`` are user errors: one line on stderr,
    exit status 2, no traceback (unless ``--debug``). ``outputs``
    {argument dest: allowed suffixes} are output files checked before the
    command runs. Output into a pipe whose reader has gone (``| head``)
    ends the command quietly with status 141, as a shell tool killed by SIGPIPE.
    """
    try:
        try:
            return _run(prog, description, commands, argv, errors, outputs)
        finally:
            sys.stdout.flush()  # inside the try: a reader gone shows here, not at exit
    except BrokenPipeError:
        # Point stdout at /dev/null so the interpreter's own flush at exit cannot fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


def _run(prog, description, commands, argv, errors, outputs):
    """Parse, check the outputs, run the command: the body of :func:`run`."""
    argv = sys.argv[1:] if argv is None else list(argv)
    end = argv.index('--') if '--' in argv else len(argv)
    debug = '--debug' in argv[:end]
    argv = [a for i, a in enumerate(argv) if a != '--debug' or i >= end]
    known = {command_name(m) for m in commands}
    first = next((a for a in argv if not a.startswith('-')), None)
    args = build_parser(prog, description, commands,
                        first if first in known else None).parse_args(argv)
    try:
        check_outputs(args, outputs or {})
        return int(args.func(args) or 0)
    except errors as err:
        if debug:
            traceback.print_exc()
        print(f'{prog} {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``rotor-model`` CLI; returns the process exit status."""
    # Figures are only ever saved to files: a non-interactive backend unless the user chose
    # one (set here, not at import of rotor_model.plots, so library users keep theirs).
    os.environ.setdefault('MPLBACKEND', 'Agg')
    return run('rotor-model', 'Rotordynamics FE model of engine/dynamometer drivelines: modes, '
               'Campbell diagrams, critical speeds, forced response, U-joints, studies.',
               COMMANDS, argv, outputs=OUTPUT_OPTIONS)


if __name__ == '__main__':
    sys.exit(main())
