"""The offline replay in its parts (issue 16): small modules, keyword results, no print."""
import ast
import logging
import os

import pytest
from rotor_monitor.cli import main as cli_main
from rotor_monitor.offline.result import ReplayResult

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OFFLINE = os.path.join(ROOT, 'rotor_monitor', 'offline')
# The replay and its parts (report*.py is the report's).
REPLAY_MODULES = ('replay.py', 'settings.py', 'series.py', 'result.py', 'provenance.py',
                  'gate.py', 'reading.py', 'sensor_problems.py', 'order_replay.py',
                  'alarm_replay.py')


def test_replay_result_is_built_with_keywords_only():
    """No 19-argument positional construction: a ReplayResult names each of its parts."""
    with pytest.raises(TypeError):
        ReplayResult(*[None] * 19)


@pytest.mark.parametrize('name', REPLAY_MODULES)
def test_replay_modules_are_small_and_do_not_print(name):
    """Each part holds one concern (<= 400 lines) and tells its user through logging."""
    with open(os.path.join(OFFLINE, name), encoding='utf-8') as stream:
        text = stream.read()
    assert text.count('\n') <= 400, f'{name}: {text.count(chr(10))} lines'
    calls = [node for node in ast.walk(ast.parse(text))
             if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and
             node.func.id == 'print']
    assert not calls, f'{name}: print() at line {calls[0].lineno}'
    assert 'sys.stderr.write' not in text


def test_a_failed_replay_is_logged_and_shown_once_on_stderr(tmp_path, monkeypatch, capsys,
                                                            caplog):
    """The CLI shows what the library logs, once, with its prefix; the handler goes after."""
    import rotor_monitor.commands.replay as command

    def broken(*args, **kwargs):
        raise OSError('disk on fire (simulated)')
    monkeypatch.setattr(command, 'replay', broken)
    bag = tmp_path / 'bag'
    bag.mkdir()
    config = os.path.join(ROOT, 'config', 'example_rig.yaml')
    out = tmp_path / 'report'
    with pytest.raises(OSError):  # not the user's input: a traceback, not exit 2
        cli_main(['replay', str(bag), '--config', config, '--report', str(out), '--quiet',
                  '--no-catalog'])
    err = capsys.readouterr().err
    line = f'rotor-monitor replay: failed; no report written, {out} was not created'
    assert err.count(line) == 1, err
    assert [r.levelno for r in caplog.records if 'no report written' in r.getMessage()] == \
        [logging.ERROR]
    assert not logging.getLogger('rotor_monitor.offline').handlers
    assert not out.exists()


def test_a_rig_is_solved_once_per_content(monkeypatch):
    """A campaign worker solves each rig once: same content reused, any change solved again."""
    from rotor_model.config import load_config
    import rotor_monitor.offline.replay as replay_module
    solved = []

    def fake_solve(rig, n_modes):
        solved.append((rig.rig, n_modes))
        return object()
    monkeypatch.setattr(replay_module, 'compute_prediction', fake_solve)
    monkeypatch.setattr(replay_module, 'as_received', lambda prediction: prediction)
    monkeypatch.setattr(replay_module, '_PREDICTIONS', {})
    monkeypatch.setenv('ROTOR_MONITOR_CACHE_DIR', 'off')  # this process's memory only
    rig = load_config(os.path.join(ROOT, 'config', 'example_rig.yaml'))
    first = replay_module.prediction_for(rig, 16)
    assert replay_module.prediction_for(load_config(os.path.join(
        ROOT, 'config', 'example_rig.yaml')), 16) is first
    assert len(solved) == 1
    stiffer = rig.model_copy(deep=True)
    stiffer.bearings[0].k.yy *= 1.01
    assert replay_module.prediction_for(stiffer, 16) is not first
    assert replay_module.prediction_for(rig, 8) is not first
    assert len(solved) == 3
    for n in range(replay_module.PREDICTIONS_KEPT + 2):  # bounded: the oldest go first
        replay_module.prediction_for(rig, 20 + n)
    assert len(replay_module._PREDICTIONS) == replay_module.PREDICTIONS_KEPT
