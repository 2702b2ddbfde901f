"""
The on-disk prediction cache: later replay processes load the solve, never a wrong one.

Every test points the cache at its own tmp_path (ROTOR_MONITOR_CACHE_DIR) and
empties the replay's in-process memory, so nothing is read from or written to
the user's ~/.cache.
"""
import dataclasses
import logging
import multiprocessing
import os
from pathlib import Path
import time

import numpy as np
import pytest
from rotor_model.config import load_config
from rotor_model.results import InstabilityOnset
from rotor_monitor.analysis import prediction_cache
from rotor_monitor.analysis.prediction import as_received, compute_prediction
from rotor_monitor.analysis.resonance_pairing import prediction_covering
import rotor_monitor.offline.replay as replay_module
from rotor_monitor.records import Prediction

TINY_RIG = Path(__file__).parent / 'data' / 'h4_tiny_rig.yaml'   # 30 DOF: a solve in ~0.3 s
N_MODES = 4


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """Return the test's cache folder (the replay's in-process memory emptied)."""
    folder = tmp_path / 'cache'
    monkeypatch.setenv(prediction_cache.CACHE_ENV, str(folder))
    monkeypatch.setattr(replay_module, '_PREDICTIONS', {})
    return folder


@pytest.fixture
def solves(monkeypatch):
    """Return the list of the replay's solves, one entry per solve (which still runs)."""
    calls = []

    def counted(rig, n_modes):
        calls.append((rig.rig, n_modes))
        return compute_prediction(rig, n_modes=n_modes)
    monkeypatch.setattr(replay_module, 'compute_prediction', counted)
    return calls


def _fresh_process(monkeypatch):
    """Forget what this process solved, as a new replay process would."""
    monkeypatch.setattr(replay_module, '_PREDICTIONS', {})


def assert_same_prediction(a: Prediction, b: Prediction) -> None:
    """Assert two Predictions are equal to the last bit in every number, name and label."""
    assert (a.rig, a.config_sha256) == (b.rig, b.config_sha256)
    assert a.critical_speeds == b.critical_speeds       # dataclass ==: every float exact
    ca, cb = a.campbell, b.campbell
    np.testing.assert_array_equal(ca.speeds_rpm, cb.speeds_rpm, strict=True)
    assert [(m.index, m.family, m.whirl) for m in ca.modes] == \
        [(m.index, m.family, m.whirl) for m in cb.modes]
    for ma, mb in zip(ca.modes, cb.modes):
        np.testing.assert_array_equal(ma.frequency_hz, mb.frequency_hz, strict=True)
        np.testing.assert_array_equal(ma.damping_ratio, mb.damping_ratio, strict=True)
    assert (ca.orders, ca.operating_range_rpm, ca.critical_speeds, ca.instability_onsets,
            ca.speed_range_note) == (cb.orders, cb.operating_range_rpm, cb.critical_speeds,
                                     cb.instability_onsets, cb.speed_range_note)


def test_second_process_loads_the_solved_prediction_to_the_last_bit(
        cache, solves, monkeypatch):
    """A hit: solved once, then loaded in a fresh process, equal in every bit."""
    rig = load_config(TINY_RIG)
    solved, origin = replay_module.kept_prediction(rig, N_MODES)
    assert origin['source'] == 'solved' and solves == [(rig.rig, N_MODES)]
    assert len(list(cache.glob('*.json'))) == 1
    assert replay_module.kept_prediction(rig, N_MODES)[1]['source'] == 'memory'
    _fresh_process(monkeypatch)
    loaded, origin = replay_module.kept_prediction(load_config(TINY_RIG), N_MODES)
    assert origin['source'] == 'cache' and len(solves) == 1
    assert solved.critical_speeds, 'the tiny rig has a critical speed to compare'
    assert_same_prediction(loaded, solved)
    assert_same_prediction(loaded, as_received(compute_prediction(rig, n_modes=N_MODES)))


def test_onsets_and_every_float_survive_the_file(cache):
    """Onsets (not in the legacy tables) and awkward floats come back exactly."""
    prediction = as_received(compute_prediction(load_config(TINY_RIG), n_modes=N_MODES))
    mode = prediction.campbell.modes[1]
    mode.frequency_hz[3] = np.nextafter(mode.frequency_hz[3], np.inf)   # last bit set
    mode.damping_ratio[0] = 1e-310                                        # subnormal
    prediction.campbell.instability_onsets = [InstabilityOnset(
        rpm=6852.000000000001, mode_index=2, family='lateral', whirl='forward',
        frequency_hz=101.1, min_damping_ratio=-0.0123, min_damping_rpm=7999.5,
        mechanism='rotating damping (shafts a)', from_start=False)]
    parts = {'kind': 'test', 'n_modes': N_MODES}
    back = prediction_cache.decode(prediction_cache.encode(prediction, parts), parts)
    assert_same_prediction(back, prediction)


def test_another_rig_content_or_mode_count_is_solved_again(cache, solves, monkeypatch):
    """A miss on any change of the config's content (a 1 % stiffer bearing) or of n_modes."""
    rig = load_config(TINY_RIG)
    replay_module.kept_prediction(rig, N_MODES)
    stiffer = rig.model_copy(deep=True)
    stiffer.bearings[0].k.yy *= 1.01
    _fresh_process(monkeypatch)
    other, origin = replay_module.kept_prediction(stiffer, N_MODES)
    assert origin['source'] == 'solved'
    assert other.critical_speeds[0].rpm != \
        replay_module.kept_prediction(rig, N_MODES)[0].critical_speeds[0].rpm
    assert replay_module.kept_prediction(rig, N_MODES + 1)[1]['source'] == 'solved'
    assert len(solves) == 3 and len(list(cache.glob('*.json'))) == 3


def test_other_model_code_is_solved_again(cache, solves, monkeypatch):
    """A miss when the version key (package, numpy, scipy, model sources) changes."""
    rig = load_config(TINY_RIG)
    replay_module.kept_prediction(rig, N_MODES)
    _fresh_process(monkeypatch)
    monkeypatch.setattr(prediction_cache, 'version_key', lambda: 'f' * 64)
    assert replay_module.kept_prediction(rig, N_MODES)[1]['source'] == 'solved'
    assert len(solves) == 2


def test_version_key_covers_the_model_sources(tmp_path, monkeypatch):
    """The key hashes every source file of the model packages: an edit of one is a new key."""
    assert {'rotor_model', 'rotor_monitor.analysis.prediction'} <= \
        set(prediction_cache.MODEL_SOURCES)
    package = tmp_path / 's2_fake_model'
    (package / 'sub').mkdir(parents=True)
    (package / '__init__.py').write_text('')
    (package / 'sub' / 'stiffness.py').write_text('FACTOR = 1.0\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(prediction_cache, 'MODEL_SOURCES',
                        (*prediction_cache.MODEL_SOURCES, 's2_fake_model'))
    keys = []
    for text in ('FACTOR = 1.0\n', 'FACTOR = 1.0\n', 'FACTOR = 1.01\n'):
        (package / 'sub' / 'stiffness.py').write_text(text)
        prediction_cache.version_key.cache_clear()
        keys.append(prediction_cache.version_key())
    prediction_cache.version_key.cache_clear()
    assert keys[0] == keys[1] != keys[2] and len(keys[0]) == 64


def _damage_truncated(path: Path) -> None:
    text = path.read_text()
    path.write_text(text[:len(text) // 2])


def _damage_table(path: Path) -> None:
    text = path.read_text()
    path.write_text(text.replace('"data": [', '"data": [1.0, ', 1))   # one value too many


def _damage_version(path: Path) -> None:
    text = path.read_text()
    path.write_text(text.replace(prediction_cache.version_key(), 'e' * 64))


def _damage_bytes(path: Path) -> None:
    path.write_bytes(b'\xff\xfe\x00garbage')


@pytest.mark.parametrize('damage', [_damage_truncated, _damage_table, _damage_version,
                                    _damage_bytes])
def test_an_unusable_file_is_solved_again_with_one_warning(
        cache, solves, monkeypatch, caplog, damage):
    """Damaged, cut short, another version, not text: one warning, a solve, a good file again."""
    rig = load_config(TINY_RIG)
    solved = replay_module.kept_prediction(rig, N_MODES)[0]
    (path,) = cache.glob('*.json')
    damage(path)
    _fresh_process(monkeypatch)
    with caplog.at_level(logging.WARNING, logger=prediction_cache.__name__):
        again, origin = replay_module.kept_prediction(rig, N_MODES)
    warnings = [r for r in caplog.records if r.name == prediction_cache.__name__]
    assert len(warnings) == 1 and str(path) in warnings[0].getMessage()
    assert 'solving again' in warnings[0].getMessage()
    assert origin['source'] == 'solved' and len(solves) == 2
    assert_same_prediction(again, solved)
    _fresh_process(monkeypatch)
    assert replay_module.kept_prediction(rig, N_MODES)[1]['source'] == 'cache'


def _writer(folder: str, prediction: Prediction, parts: dict, start, rounds: int) -> None:
    """Write the same cache entry ``rounds`` times, starting with the others."""
    os.environ[prediction_cache.CACHE_ENV] = folder
    path = prediction_cache.cache_path(Path(folder), parts)
    text = prediction_cache.encode(prediction, parts)
    start.wait()
    for _ in range(rounds):
        prediction_cache._store(path, text)


def test_concurrent_writers_leave_one_file_that_always_loads(cache, caplog):
    """Four processes writing one entry at once: a reader never sees a half file."""
    prediction = as_received(compute_prediction(load_config(TINY_RIG), n_modes=N_MODES))
    parts = {'kind': 'test', 'n_modes': N_MODES}
    context = multiprocessing.get_context('fork')
    start = context.Barrier(5)
    writers = [context.Process(target=_writer, args=(str(cache), prediction, parts, start, 25))
               for _ in range(4)]
    for w in writers:
        w.start()
    start.wait()
    path = prediction_cache.cache_path(cache, parts)
    loaded = 0
    with caplog.at_level(logging.WARNING, logger=prediction_cache.__name__):
        while any(w.is_alive() for w in writers) or not loaded:
            found = prediction_cache._load(path, parts)
            if found is not None:
                loaded += 1
                assert_same_prediction(found, prediction)
    for w in writers:
        w.join(timeout=60)
        assert w.exitcode == 0
    assert not [r for r in caplog.records if r.name == prediction_cache.__name__]
    assert loaded and [p.name for p in cache.iterdir()] == [path.name]   # no temporary left


def test_a_write_interrupted_midway_leaves_nothing(cache, monkeypatch):
    """Ctrl-C before the rename: no file under the real name, and no temporary one."""
    prediction = as_received(compute_prediction(load_config(TINY_RIG), n_modes=N_MODES))
    parts = {'kind': 'test', 'n_modes': N_MODES}

    def interrupted(fd):
        raise KeyboardInterrupt
    monkeypatch.setattr(os, 'fsync', interrupted)
    with pytest.raises(KeyboardInterrupt):
        prediction_cache.cached_prediction(parts, lambda: prediction)
    monkeypatch.undo()
    monkeypatch.setenv(prediction_cache.CACHE_ENV, str(cache))
    assert not list(cache.glob('*.json')) and not list(cache.glob('.*.tmp'))
    again, origin = prediction_cache.cached_prediction(parts, lambda: prediction)
    assert origin['source'] == 'solved'
    assert prediction_cache.cached_prediction(parts, lambda: prediction)[1]['source'] == 'cache'


def test_a_killed_writers_temporary_file_is_swept_by_a_later_write(cache):
    """A temporary file an hour old (a SIGKILLed writer's) goes; a fresh one (a writer's) stays."""
    cache.mkdir(parents=True)
    stale, fresh = cache / '.abc.killed.tmp', cache / '.abc.writing.tmp'
    for path in (stale, fresh):
        path.write_text('{"half')
    old = time.time() - prediction_cache.STALE_TMP_S - 60.0
    os.utime(stale, (old, old))
    prediction = as_received(compute_prediction(load_config(TINY_RIG), n_modes=N_MODES))
    prediction_cache.cached_prediction({'kind': 'test', 'n_modes': N_MODES}, lambda: prediction)
    assert not stale.exists() and fresh.exists()
    assert len(list(cache.glob('*.json'))) == 1


def test_a_disabled_cache_never_writes(tmp_path, monkeypatch, solves):
    """ROTOR_MONITOR_CACHE_DIR=off: every process solves; nothing written anywhere."""
    monkeypatch.setenv(prediction_cache.CACHE_ENV, 'off')
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'xdg'))
    monkeypatch.setenv('HOME', str(tmp_path / 'home'))
    rig = load_config(TINY_RIG)
    for _ in range(2):
        _fresh_process(monkeypatch)
        assert replay_module.kept_prediction(rig, N_MODES)[1]['source'] == 'solved'
    assert len(solves) == 2 and not list(tmp_path.iterdir())


def test_the_default_folder_is_the_users_cache_directory(tmp_path, monkeypatch):
    """$XDG_CACHE_HOME/rotor_monitor/predictions, else ~/.cache/rotor_monitor/predictions."""
    monkeypatch.delenv(prediction_cache.CACHE_ENV, raising=False)
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'xdg'))
    assert prediction_cache.cache_dir() == tmp_path / 'xdg' / 'rotor_monitor' / 'predictions'
    monkeypatch.delenv('XDG_CACHE_HOME')
    monkeypatch.setenv('HOME', str(tmp_path / 'home'))
    assert prediction_cache.cache_dir() == \
        tmp_path / 'home' / '.cache' / 'rotor_monitor' / 'predictions'
    monkeypatch.setenv(prediction_cache.CACHE_ENV, ' OFF ')
    assert prediction_cache.cache_dir() is None


def test_an_unwritable_cache_warns_and_the_prediction_is_still_returned(
        tmp_path, monkeypatch, caplog, solves):
    """A cache folder that cannot be made (a file is in the way): one warning, no failure."""
    blocked = tmp_path / 'a_file'
    blocked.write_text('')
    monkeypatch.setenv(prediction_cache.CACHE_ENV, str(blocked / 'predictions'))
    _fresh_process(monkeypatch)
    with caplog.at_level(logging.WARNING, logger=prediction_cache.__name__):
        prediction, origin = replay_module.kept_prediction(load_config(TINY_RIG), N_MODES)
    assert origin['source'] == 'solved' and prediction.critical_speeds
    (warning,) = [r for r in caplog.records if r.name == prediction_cache.__name__]
    assert 'not written' in warning.getMessage() and 'off' in warning.getMessage()


def test_the_covering_prediction_is_cached_too(cache, monkeypatch):
    """prediction_covering's re-solve above the grid is loaded, not solved, the second time."""
    rig = load_config(TINY_RIG)
    monitored = as_received(compute_prediction(rig, n_modes=N_MODES))
    run = (0.0, 1.5 * float(np.max(monitored.campbell.speeds_rpm)))
    first = prediction_covering(monitored, rig, run, N_MODES)
    assert float(np.max(first.campbell.speeds_rpm)) > run[1]
    assert len(list(cache.glob('*.json'))) == 1

    def no_solve(*args, **kwargs):
        raise AssertionError('solved again')
    import rotor_model.modal
    import rotor_monitor.analysis.prediction
    monkeypatch.setattr(rotor_monitor.analysis.prediction, 'compute_prediction', no_solve)
    monkeypatch.setattr(rotor_model.modal, 'modes', no_solve)
    assert_same_prediction(prediction_covering(monitored, rig, run, N_MODES), first)
    higher = (0.0, run[1] * 1.01)   # another top speed is another question
    with pytest.raises(AssertionError, match='solved again'):
        prediction_covering(monitored, rig, higher, N_MODES)


def test_a_replay_says_where_its_prediction_came_from(cache, tmp_path, monkeypatch):
    """counters['prediction']: 'solved' by the first replay, 'cache' by a fresh process's."""
    from helpers import records, REPLAY_FS, REPLAY_SETTINGS, write_bag
    from rotor_monitor.sim.simulator import RigSimulator
    run = RigSimulator(TINY_RIG, sample_rate_hz=REPLAY_FS, seed=1).synthesize(
        'runup:1000:3000:4s')
    bag = write_bag(tmp_path / 'bag', records(run), 'sqlite3')
    settings = dataclasses.replace(REPLAY_SETTINGS, n_modes=N_MODES, parallel=False)
    first = replay_module.replay(bag, TINY_RIG, settings)
    assert first.counters['prediction']['source'] == 'solved'
    assert set(first.counters['prediction']) == {'source', 'cpu_s'}
    _fresh_process(monkeypatch)
    second = replay_module.replay(bag, TINY_RIG, settings)
    assert second.counters['prediction']['source'] == 'cache'
    assert_same_prediction(second.prediction, first.prediction)
    assert second.events == first.events
