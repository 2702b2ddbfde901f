"""
The ``rotor-monitor`` command line.

Each subcommand lives in a module listed in COMMANDS; the module's
``register(subparsers)`` adds its parser and sets ``func=handler(args) -> int``.
Errors a user can fix (the RotorModelError family) print one message and exit 2;
anything else is a bug and keeps its traceback (``--debug`` always shows one).
"""
import sys
from typing import Optional, Sequence

from rotor_model.cli import run
from rotor_model.errors import RotorModelError

COMMANDS = (
    'rotor_monitor.commands.up',
    'rotor_monitor.commands.alarms',
    'rotor_monitor.commands.simulate',
    'rotor_monitor.commands.demo',
    'rotor_monitor.commands.replay',
    'rotor_monitor.commands.campaign',
)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``rotor-monitor`` CLI; return the process exit status."""
    return run('rotor-monitor', 'Live ROS 2 monitoring of a test rig against its rotordynamics '
               'model.', COMMANDS, argv, errors=(RotorModelError,))


if __name__ == '__main__':
    sys.exit(main())
