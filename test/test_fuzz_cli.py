"""
Property-based fuzzing of ``rotor-model`` argument vectors (hypothesis).

``main(argv)`` runs in-process on the small test rig and on hostile files;
every vector ends in exit 0, or exit 2 with an ``error:`` line, and never a
traceback. Counts are drawn small (cheap to run) or huge (must be refused
before any work), so each example is bounded in time and memory.
"""
import os

from hypothesis import example, given, HealthCheck, settings
from hypothesis import strategies as st
import pytest
from rotor_model.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(ROOT, 'test', 'data', 'h4_tiny_rig.yaml')


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Hostile config files and output paths, made once."""
    folder = tmp_path_factory.mktemp('fuzz_cli')
    tiny = open(TINY, 'rb').read()
    made = {'tiny': TINY, 'device': '/dev/zero', 'missing': str(folder / 'missing.yaml'),
            'folder': str(folder)}
    for name, content in {'latin1': tiny.replace(b'tiny', b'tin\xff'),
                          'dupkey': tiny + b'rig: again\n',
                          'truncated': tiny[:len(tiny) // 2],
                          'empty': b''}.items():
        path = folder / f'{name}.yaml'
        path.write_bytes(content)
        made[name] = str(path)
    made['out'] = str(folder)
    return made


NUMBER_TEXT = st.one_of(st.integers(-3, 40).map(str), st.integers(10**6, 10**15).map(str),
                        st.sampled_from(['nan', 'inf', '-inf', '1e309', '', 'x', '3.5', '0x10',
                                         '1e9', '-0']))
GRID_TEXT = st.one_of(
    st.tuples(st.integers(-100, 6000), st.integers(-100, 8000), st.integers(-2, 12))
    .map(lambda t: f'{t[0]}:{t[1]}:{t[2]}'),
    st.tuples(st.integers(0, 10), st.integers(100, 8000), st.integers(10**5, 10**12))
    .map(lambda t: f'{t[0]}:{t[1]}:{t[2]}'),
    st.sampled_from(['0:6000', '::', 'a:b:c', 'nan:1:3', '0:inf:3', '1:2:3:4', '0:6000:1e9']))
STATIONS = st.sampled_from(['a@200 mm:y', 'a@start:z', 'mid_y', 'a@2 m:y', 'a@-1 m:y', 'nope',
                            'a@200 mm:w', 'ground:y', ':', 'a@10**10 m:y', 'a@1 m / 0:y'])
OUTPUT_NAMES = st.sampled_from(['x.txt', 'x', 'out.png', 'out.csv', '', 'sub/missing/x.png',
                                '/proc/x.png', '/proc/x.csv', '.', 'folder'])
CONFIGS = st.sampled_from(['tiny', 'tiny', 'device', 'missing', 'folder', 'latin1',
                           'dupkey', 'truncated', 'empty'])


def _path(files, name):
    return os.path.join(files['out'], name) if name not in ('folder', '.') and \
        not name.startswith('/') else (files['folder'] if name == 'folder' else name)


@st.composite
def argv_vectors(draw):
    """One command line: a command, a config (often a hostile file) and fuzzed options."""
    command = draw(st.sampled_from(['validate', 'modes', 'critical-speeds', 'campbell', 'frf',
                                    'unbalance', 'nonsense']))
    argv = [command, draw(CONFIGS)]
    options = {
        'modes': {'--count': NUMBER_TEXT, '--speed': NUMBER_TEXT},
        'critical-speeds': {'--count': NUMBER_TEXT},
        'campbell': {'--count': NUMBER_TEXT, '--speeds': GRID_TEXT, '--plot': OUTPUT_NAMES,
                     '--orders': st.sampled_from(['1,2', '0', '-1', 'inf', 'x', ',', '1e9'])},
        'frf': {'--input': STATIONS, '--output': STATIONS, '--freqs': GRID_TEXT,
                '--speed': NUMBER_TEXT, '--csv': OUTPUT_NAMES,
                '--kind': st.sampled_from(['receptance', 'mobility', 'bogus'])},
        'unbalance': {'--at': STATIONS, '--me': st.sampled_from(['20 g*mm', '-1 kg*m', '1e300',
                                                                 '10**10 kg*m', 'x']),
                      '--speeds': GRID_TEXT, '--phase': NUMBER_TEXT, '--output': STATIONS},
    }.get(command, {})
    for option, values in options.items():
        if draw(st.booleans()):
            argv += [option, draw(values)]
    if draw(st.integers(0, 9)) == 0:
        argv.append(draw(st.sampled_from(['--json', '--bogus', '--debug', '--'])))
    return argv


def _resolve(argv, files):
    out = list(argv)
    out[1] = files.get(out[1], out[1])
    for i, arg in enumerate(out[:-1]):
        if arg in ('--plot', '--csv'):
            out[i + 1] = _path(files, out[i + 1])
    return out


@pytest.mark.timeout(300)
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(argv=argv_vectors())
@example(argv=['validate', 'device'])
@example(argv=['modes', 'tiny', '--count', '100000'])
@example(argv=['critical-speeds', 'tiny', '--count', '1000'])
@example(argv=['campbell', 'tiny', '--plot', 'x.txt'])
@example(argv=['campbell', 'tiny', '--speeds', '0:6000:100000'])
@example(argv=['frf', 'tiny', '--input', 'a@200 mm:y', '--output', 'mid_y', '--csv', 'folder'])
@example(argv=['frf', 'tiny', '--input', 'a@200 mm:y', '--output', 'mid_y', '--csv',
               '/proc/x.csv'])
def test_every_argument_vector_exits_0_or_2_without_a_traceback(files, capsys, argv):
    capsys.readouterr()     # one fixture for all examples: start from empty buffers
    argv = _resolve(argv, files)
    try:
        code = main(argv)
    except SystemExit as stop:      # argparse: usage errors exit 2, --help exits 0
        code = stop.code
    out, err = capsys.readouterr()
    debug = '--debug' in argv[:argv.index('--') if '--' in argv else len(argv)]
    assert code in (0, 2), (argv, code, err)
    if not debug:
        assert 'Traceback' not in err, (argv, err)
    if code == 2:
        assert 'error:' in err.strip().splitlines()[-1], (argv, err)
    assert len(err) < 5000 or debug, (argv, len(err))
