"""rotor-model campbell and critical-speeds: progress bar on a terminal, none with --quiet."""
import io
import json
import os
import sys

import pytest
from rotor_model import cli as model_cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RIG = os.path.join(ROOT, 'config', 'example_rig.yaml')
# Five speeds: the bar ends at 5/5.
ARGV = [RIG, '--speeds', '0:6000:5', '--count', '6', '--json']


class Terminal(io.StringIO):
    """A stderr that says it is a terminal (the bar is drawn on terminals only)."""

    def isatty(self) -> bool:
        return True


def run_on_terminal(monkeypatch, capsys, argv):
    """Run the CLI with a terminal stderr; return (status, stdout, stderr text)."""
    err = Terminal()
    monkeypatch.setattr(sys, 'stderr', err)
    status = model_cli.main(argv)
    return status, capsys.readouterr().out, err.getvalue()


@pytest.mark.slow
@pytest.mark.parametrize('command', ['campbell', 'critical-speeds'])
def test_quiet_silences_the_progress_bar_and_changes_no_number(monkeypatch, capsys, command):
    """A terminal sees 'campbell [#...] 5/5'; with --quiet nothing; the JSON is the same."""
    status, out, err = run_on_terminal(monkeypatch, capsys, [command, *ARGV])
    assert status == 0 and 'campbell [' in err and '5/5' in err, err
    status, quiet_out, quiet_err = run_on_terminal(monkeypatch, capsys,
                                                   [command, *ARGV, '--quiet'])
    assert status == 0 and 'campbell [' not in quiet_err, quiet_err
    shown, quiet = json.loads(out), json.loads(quiet_out)
    assert [c['rpm'] for c in quiet['critical_speeds']] == pytest.approx(
        [c['rpm'] for c in shown['critical_speeds']], rel=1e-12)


def test_quiet_is_in_the_help_of_both(capsys):
    """Both commands list --quiet with what it does (as frf, sweep and ujoint-stability)."""
    for command in ('campbell', 'critical-speeds'):
        with pytest.raises(SystemExit):
            model_cli.main([command, '--help'])
        text = ' '.join(capsys.readouterr().out.split())
        assert '--quiet no progress bar on stderr' in text, text
