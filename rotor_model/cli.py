"""
The ``rotor-model`` command line.

Each subcommand lives in a module listed in COMMANDS; the module's
``register(subparsers)`` adds its parser and sets ``func=handler(args) -> int``.
Errors a user can fix print one message and exit 2, never a traceback.
"""
import argparse
import importlib
import sys

from rotor_model.errors import RotorModelError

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


def command_name(module):
    """CLI name of a command module: ``...critical_speeds`` -> ``critical-speeds``, no ``_cmd``."""
    return module.rsplit('.', 1)[1].removesuffix('_cmd').replace('_', '-')


def build_parser(prog, description, commands, only=None):
    """
    Return an argparse parser with the subcommands of ``commands`` (module names).

    ``only`` names one command whose module alone is imported, so a command
    does not pay the start-up time of every other command's dependencies.
    """
    parser = argparse.ArgumentParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in commands:
        if only is None or command_name(name) == only:
            importlib.import_module(name).register(sub)
    return parser


def run(prog, description, commands, argv=None, errors=(RotorModelError,)):
    """
    Parse ``argv``, run the chosen subcommand and return the exit status.

    Exceptions of the types in ``errors`` are user errors: one line on stderr,
    exit status 2, no traceback.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    known = {command_name(m) for m in commands}
    first = next((a for a in argv if not a.startswith('-')), None)
    args = build_parser(prog, description, commands,
                        first if first in known else None).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except errors as err:
        print(f'{prog} {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def main(argv=None):
    """Run the ``rotor-model`` CLI; returns the process exit status."""
    return run('rotor-model', 'Rotordynamics FE model of engine/dynamometer drivelines: modes, '
               'Campbell diagrams, critical speeds, forced response, U-joints, studies.',
               COMMANDS, argv)


if __name__ == '__main__':
    sys.exit(main())
