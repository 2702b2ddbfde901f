"""
The ``rotor-monitor`` command line.

Each subcommand lives in a module listed in COMMANDS; the module's
``register(subparsers)`` adds its parser and sets ``func=handler(args) -> int``.
Errors a user can fix print one message and exit 2, never a traceback.
"""
import argparse
import importlib
import sys

from rotor_model.errors import RotorModelError

COMMANDS = (
    'rotor_monitor.up',
    'rotor_monitor.simulate_cmd',
    'rotor_monitor.demo',
    'rotor_monitor.replay_cmd',
)


def build_parser():
    """Return the argparse parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog='rotor-monitor',
        description='Live ROS 2 monitoring of a test rig against its rotordynamics model.')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv=None):
    """Run the CLI; return the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (RotorModelError, ValueError) as err:
        print(f'rotor-monitor {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
