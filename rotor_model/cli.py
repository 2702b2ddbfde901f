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
)


def command_name(module):
    """CLI name of a command module: ``...commands.critical_speeds`` -> ``critical-speeds``."""
    return module.rsplit('.', 1)[1].replace('_', '-')


def build_parser(only=None):
    """
    Return the argparse parser with the registered subcommands.

    ``only`` names one command whose module alone is imported, so a command
    does not pay the start-up time of every other command's dependencies.
    """
    parser = argparse.ArgumentParser(
        prog='rotor-model',
        description='Rotordynamics FE model of engine/dynamometer drivelines: modes, Campbell '
                    'diagrams, critical speeds, forced response, U-joints, studies.')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in COMMANDS:
        if only is None or command_name(name) == only:
            importlib.import_module(name).register(sub)
    return parser


def main(argv=None):
    """Run the CLI; returns the process exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    known = {command_name(m) for m in COMMANDS}
    first = next((a for a in argv if not a.startswith('-')), None)
    parser = build_parser(first if first in known else None)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RotorModelError as err:
        print(f'rotor-model {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
