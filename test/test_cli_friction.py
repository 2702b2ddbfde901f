"""
CLI friction of both command lines: help text, start-up imports, closed pipes, SocketCAN.

Every numeric option of every subcommand of ``rotor-model`` and
``rotor-monitor`` says its unit or its default, no help shows raw reST
backticks; ``--help`` lists the commands without importing scipy,
matplotlib, pint or rclpy (the start-up time is in bench/cli_startup.py);
output into a pipe whose reader is gone ends quietly; a SocketCAN bus
that cannot open says why and how to create vcan.
"""
import argparse
import errno
import os
import re
import subprocess
import sys

import can
import pytest
from rotor_model import cli as model_cli
from rotor_model.errors import RotorModelError
from rotor_monitor import cli as monitor_cli
from rotor_monitor.commands import simulate as simulate_cmd

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RIG = os.path.join(ROOT, 'config', 'example_rig.yaml')
CLIS = {'rotor-model': model_cli.COMMANDS, 'rotor-monitor': monitor_cli.COMMANDS}
# A unit after a number ('4096 Hz', '30 s'), a unit word, or a stated default.
UNIT_OR_DEFAULT = re.compile(
    r'\d\s*(s|ms|m|mm|Hz|rpm|N|kg|deg|%|dB)\b|%|\bdefault\b|\b(rpm|Hz|mm/s|m/s\^2|m/s|N\*m|'
    r'N m|N/m|kg m\^2|kg|deg|rad|dB|seconds?|percent|fraction)\b', re.IGNORECASE)
HEAVY = ('scipy', 'matplotlib', 'pint', 'rclpy', 'rerun', 'rotor_model.assembly')


def subcommands(prog):
    """Yield (name, subparser) of every subcommand of ``prog`` (all modules imported)."""
    parser = model_cli.build_parser(prog, '', CLIS[prog])
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    yield from sub.choices.items()


def numeric(action):
    """Return whether an option takes a number (int/float type, numeric or quantity default)."""
    if action.nargs == 0 or not action.option_strings:
        return False
    default = action.default
    return action.type in (int, float) or (
        isinstance(default, (int, float)) and not isinstance(default, bool)) or (
        isinstance(default, str) and re.match(r'[-+]?[.\d]', default) is not None)


@pytest.mark.parametrize('prog', sorted(CLIS))
def test_every_numeric_option_says_its_unit_or_default_and_no_help_has_backticks(prog):
    """Walk each subcommand's argparse actions: units/defaults in numeric help, plain text."""
    missing, backticks = [], []
    for name, parser in subcommands(prog):
        if '`' in (parser.description or ''):
            backticks.append(f'{name} (description)')
        for action in parser._actions:
            text = (action.help or '') % {'default': action.default, 'prog': name}
            if '`' in text:
                backticks.append(f'{name} {"/".join(action.option_strings)}')
            if numeric(action) and not UNIT_OR_DEFAULT.search(text):
                missing.append(f'{name} {"/".join(action.option_strings)}: {text!r}')
    assert not missing, f'{prog}: numeric options without a unit or default: {missing}'
    assert not backticks, f'{prog}: raw reST backticks in help: {backticks}'


@pytest.mark.parametrize('prog, module', [('rotor-model', 'rotor_model.cli'),
                                          ('rotor-monitor', 'rotor_monitor.cli')])
def test_top_level_help_lists_every_command_without_heavy_imports(prog, module):
    """``--help`` reads the commands' one-line help from their source: no scipy, no rclpy."""
    code = (f'import sys\nfrom {module} import main\ntry:\n    main(["--help"])\n'
            'except SystemExit:\n    pass\n'
            f'print("HEAVY", sorted(m for m in {HEAVY!r} if m in sys.modules))')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    assert 'HEAVY []' in done.stdout, done.stdout[-500:]
    for command in CLIS[prog]:
        name = model_cli.command_name(command)
        assert re.search(rf'^\s+{re.escape(name)}\b', done.stdout, re.MULTILINE), \
            (name, done.stdout)
    # The listed line is the module's own help (one place), read from its source.
    help_text = model_cli.command_help(CLIS[prog][0])
    assert help_text and ' '.join(help_text.split()[:3]) in ' '.join(done.stdout.split())


@pytest.mark.slow
@pytest.mark.parametrize('argv, statuses', [
    (['rotor_model.cli', 'modes', RIG, '--count', '40'], {141}),
    (['rotor_monitor.cli', 'simulate', '--profile', 'runup:1000:1100:0.5s', '--can-log',
      'PLACEHOLDER.log'], {141}),
    # argparse itself ignores a failed write of the help (then exits 0).
    (['rotor_model.cli', '--help'], {0, 141}),
    (['rotor_monitor.cli', 'simulate', '--help'], {0, 141})])
def test_output_into_a_closed_pipe_ends_quietly(argv, statuses, tmp_path):
    """The reader is gone before the first line: no BrokenPipeError traceback, status 141."""
    argv = [str(tmp_path / 'run.log') if a == 'PLACEHOLDER.log' else a for a in argv]
    read, write = os.pipe()
    os.close(read)
    try:
        done = subprocess.run([sys.executable, '-m', *argv], stdout=write,
                              stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=300)
    finally:
        os.close(write)
    assert 'Traceback' not in done.stderr and 'BrokenPipe' not in done.stderr, done.stderr
    assert done.returncode in statuses, done.stderr


@pytest.mark.parametrize('code, says', [
    (errno.EAFNOSUPPORT, 'this kernel has no SocketCAN support'),
    (errno.ENODEV, "there is no CAN interface 'vcan0' on this machine")])
def test_socketcan_that_cannot_open_says_why_and_how_to_create_vcan(monkeypatch, code, says):
    """One line: the cause, the vcan commands and the virtual alternative."""
    def refuse(**kwargs):
        raise OSError(code, os.strerror(code))
    monkeypatch.setattr(can, 'Bus', refuse)
    with pytest.raises(RotorModelError) as caught:
        simulate_cmd.open_bus('socketcan:vcan0')
    text = str(caught.value)
    assert '\n' not in text and text.startswith("--bus 'socketcan:vcan0': " + says)
    assert simulate_cmd.VCAN_SETUP in text and '--bus virtual' in text


def test_simulate_on_socketcan_exits_2_with_the_hint(monkeypatch, capsys):
    """The command prints that one line and exits 2 (no traceback)."""
    def refuse(**kwargs):
        raise OSError(errno.EAFNOSUPPORT, 'Address family not supported by protocol')
    monkeypatch.setattr(can, 'Bus', refuse)
    status = monitor_cli.main(['simulate', '--profile', 'runup:1000:1100:0.2s',
                               '--bus', 'socketcan:vcan0'])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert 'sudo modprobe vcan' in err and 'Traceback' not in err


def run_with_terminal_stderr(argv):
    """Run ``python -m argv`` with stderr on a pseudo-terminal; return (stdout, stderr text)."""
    import pty
    main_fd, terminal = pty.openpty()
    try:
        proc = subprocess.Popen([sys.executable, '-m', *argv], stdout=subprocess.PIPE,
                                stderr=terminal, cwd=ROOT, text=True)
        os.close(terminal)
        chunks = []
        while True:
            try:
                chunk = os.read(main_fd, 4096)
            except OSError:  # EIO: the child closed its end
                break
            if not chunk:
                break
            chunks.append(chunk)
        out, _ = proc.communicate(timeout=300)
    finally:
        os.close(main_fd)
    assert proc.returncode == 0, b''.join(chunks)
    return out, b''.join(chunks).decode(errors='replace')


@pytest.mark.slow
def test_frf_on_a_long_grid_shows_progress_on_a_terminal_only():
    """A terminal sees 'frf [###...] 5/5'; --quiet and a pipe see none; same numbers."""
    import json
    argv = ['rotor_model.cli', 'frf', RIG, '--input', 'engine_block:z', '--output', 'pb_y',
            '--freqs', '1:500:1000', '--json']
    out, err = run_with_terminal_stderr(argv)
    assert 'frf [' in err and '5/5' in err, err
    quiet_out, quiet_err = run_with_terminal_stderr(argv + ['--quiet'])
    assert 'frf [' not in quiet_err
    piped = subprocess.run([sys.executable, '-m', *argv], capture_output=True, text=True,
                           cwd=ROOT, timeout=300)
    assert piped.returncode == 0 and 'frf [' not in piped.stderr
    shown, plain = json.loads(out)['outputs']['pb_y'], json.loads(piped.stdout)['outputs']['pb_y']
    assert len(shown['real']) == 1000
    for part in ('real', 'imag'):
        assert shown[part] == pytest.approx(plain[part], rel=1e-12, abs=1e-30)
