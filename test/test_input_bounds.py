"""
Hostile input on the model side: each case from the fuzz campaign of issue 12.

Unit strings are not evaluated, impossible rigs are refused naming the field,
the YAML reader is bounded (keys, aliases, depth, size, encoding), and the CLI
refuses out-of-range requests in one line, exit 2, before doing the work.
"""
import copy
import os
import subprocess
import sys
import tracemalloc

import pytest
from rotor_model import errors
from rotor_model.cli import main
from rotor_model.config import load_config, load_document, MAX_CONFIG_BYTES
from rotor_model.errors import (
    ConfigError,
    InputFileError,
    QuantityError,
    RotorModelError,
    UsageError,
    WorkLimitError,
)
from rotor_model.units import parse_quantity

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLE = os.path.join(ROOT, 'config', 'example_rig.yaml')
TINY = os.path.join(ROOT, 'test', 'data', 'h4_tiny_rig.yaml')


def _refusal(document):
    with pytest.raises(ConfigError) as err:
        load_config(document)
    return str(err.value)


@pytest.fixture(scope='module')
def example():
    return load_document(EXAMPLE)


# -- unit strings -------------------------------------------------------------------------------
@pytest.mark.timeout(30)
@pytest.mark.parametrize('text', ['10**10**10 m', '2**3 m', '1 m / 0', '1 m * 10', '(1+1) m',
                                  '1 m^100/m^99'])
def test_unit_strings_are_read_by_a_grammar_not_evaluated(text):
    with pytest.raises(QuantityError) as err:
        parse_quantity(text, 'm', 'shafts[0].sections[0].length')
    message = str(err.value)
    assert message.startswith('shafts[0].sections[0].length: ') and '\n' not in message
    assert len(message) < 400


@pytest.mark.parametrize('value, unit, limit', [(1e300, 'Pa', '1e+13 Pa'),
                                                ('1e300 m', 'm', '1000 m'),
                                                ('2e6 t', 'kg', '1e+06 kg')])
def test_implausible_magnitudes_state_the_allowed_range(value, unit, limit):
    with pytest.raises(QuantityError) as err:
        parse_quantity(value, unit, 'f')
    assert 'beyond any plausible' in str(err.value) and f'(|value| <= {limit})' in str(err.value)


def test_the_grammar_converts_what_configs_use_but_no_arithmetic():
    with pytest.raises(QuantityError, match='where a unit name is expected'):
        parse_quantity('3 * 2 N m', 'N*m', 'f')
    assert parse_quantity('3 N m', 'N*m', 'f') == pytest.approx(3.0)
    assert parse_quantity('50 1/s', 'Hz', 'f') == pytest.approx(50.0)
    assert parse_quantity('2 kg/(m*s)', 'Pa*s', 'f') == pytest.approx(2.0)
    assert parse_quantity('1 m/s^2/N', 'm/s**2/N', 'f') == pytest.approx(1.0)
    assert parse_quantity('-90 deg', 'rad', 'f') == pytest.approx(-1.5707963, rel=1e-7)


def test_value_errors_of_the_config_name_field_and_limit(example):
    for name in ('example_rig', 'secrl_yasa', 'secrl_yasa_short_shaft', 'smearf_4hp'):
        load_config(os.path.join(ROOT, 'config', f'{name}.yaml'))   # the shipped rigs are valid
    load_config(TINY)
    doc = copy.deepcopy(example)
    doc['materials']['steel']['E'] = 1e300
    doc['shafts'][0]['sections'][0]['outer_diameter'] = 1e300
    text = _refusal(doc)
    assert 'materials.steel.E = 1e+300' in text and '1e+13 Pa' in text
    assert 'shafts[0].sections[0].outer_diameter = 1e+300' in text and '1000 m' in text


# -- physically impossible rigs -----------------------------------------------------------------
def _set(path, value):
    def change(doc):
        node = doc
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value
    return change


def _ujoint(angle):
    def change(doc):
        doc['couplings'][0].update(model='ujoint', misalignment_angle=angle)
    return change


def _dupe_mount(doc):
    mounts = doc['bodies'][0]['mounts']
    mounts[0]['name'] = mounts[1]['name'] = 'front'


IMPOSSIBLE = {
    'negative bearing stiffness': (_set(['bearings', 0, 'k', 'yy'], '-1e6 N/m'),
                                   'bearings[0].k.yy', 'greater than or equal to 0'),
    'negative bearing damping': (_set(['bearings', 0, 'c'], {'zz': -5.0}),
                                 'bearings[0].c.zz', 'greater than or equal to 0'),
    'cross damping that feeds energy': (_set(['bearings', 0, 'c'],
                                             {'yy': 1, 'zz': 1, 'yz': 5, 'zy': 5}),
                                        'bearings[0].c', 'feed energy'),
    'zero body inertia': (_set(['bodies', 0, 'inertia', 'xx'], 0), 'bodies[0].inertia.xx',
                          'greater than 0'),
    'inertia not positive definite': (_set(['bodies', 0, 'inertia'],
                                           {'xx': 1, 'yy': 1, 'zz': 1, 'xy': 2}),
                                      'bodies[0].inertia', 'not positive definite'),
    'inertia breaking the triangle inequality': (_set(['bodies', 0, 'inertia'],
                                                      {'xx': 1, 'yy': 1, 'zz': 5}),
                                                 'bodies[0].inertia', 'triangle inequality'),
    'disk polar above twice diametral': (_set(['disks', 0, 'diametral_inertia'], 1e-6),
                                         'disks[0]', 'Ip <= 2 Id'),
    'NaN speed ratio': (_set(['shafts', 0, 'speed_ratio'], float('nan')),
                        'shafts[0].speed_ratio', 'finite'),
    'infinite stiffness scale': (_set(['bearings', 0, 'stiffness_scale'], float('inf')),
                                 'bearings[0].stiffness_scale', 'finite'),
    'infinite order': (_set(['orders'], [1.0, float('inf')]), 'orders[1]', 'finite'),
    'elements: true': (_set(['shafts', 0, 'sections', 0, 'elements'], True),
                       'shafts[0].sections[0].elements', 'boolean'),
    'boolean speed ratio': (_set(['shafts', 0, 'speed_ratio'], False),
                            'shafts[0].speed_ratio', 'boolean'),
    'U-joint at 89.9 deg': (_ujoint('89.9 deg'), 'couplings[0].misalignment_angle', '< 60 deg'),
    'U-joint at 90 deg': (_ujoint('90 deg'), 'couplings[0].misalignment_angle', '< 60 deg'),
    'U-joint at 180 deg': (_ujoint(180 * 3.141592653589793 / 180), 'misalignment_angle',
                           '< 60 deg'),
    'U-joint at 1e6 rad': (_ujoint('1e6 rad'), 'couplings[0].misalignment_angle', '< 60 deg'),
    'sensor on ground': (_set(['sensors', 0, 'at'], 'ground'), 'sensors[0].at',
                         'neither a body nor a station'),
    'sensor on no body': (_set(['sensors', 0, 'at'], 'gearbox'), 'sensors[0].at',
                          'neither a body nor a station'),
    'sensor on an unknown shaft': (_set(['sensors', 0, 'at'], 'nosuch@10 mm'), 'sensors[0].at',
                                   'shafts:'),
    'duplicate mount names': (_dupe_mount, 'bodies[0].mounts', 'repeated: front'),
    'empty name': (_set(['bearings', 0, 'name'], ''), 'bearings[0].name', 'at least 1'),
}


@pytest.mark.parametrize('case', sorted(IMPOSSIBLE))
def test_physically_impossible_rigs_are_refused_naming_the_field(case, example):
    change, field, reason = IMPOSSIBLE[case]
    doc = copy.deepcopy(example)
    change(doc)
    text = _refusal(doc)
    assert field in text and reason in text, text


# -- YAML and text ------------------------------------------------------------------------------
def test_duplicate_yaml_keys_are_refused_with_key_and_line(tmp_path):
    path = tmp_path / 'rig.yaml'
    path.write_text(open(TINY).read() + 'rig: second name\n')
    with pytest.raises(ConfigError) as err:
        load_config(str(path))
    text = str(err.value)
    assert "rig.yaml: line 21: key 'rig' is given twice" in text and 'first on line 2' in text


BOMB = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + ''.join(
    f'{chr(98 + i)}: &{chr(98 + i)} [' + ','.join([f'*{chr(97 + i)}'] * 9) + ']\n'
    for i in range(8))


@pytest.mark.timeout(30)
def test_a_billion_laughs_is_refused_in_bounded_memory():
    assert len(BOMB) < 1024
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match='expands to more than'):
            load_config(BOMB)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6


def test_recursive_aliases_and_deep_nesting_give_one_short_line():
    with pytest.raises(ConfigError, match='recursive'):
        load_config('a: &a [*a]\nb: 1\n')
    with pytest.raises(ConfigError) as err:
        load_config('rig: ' + '[' * 10000 + ']' * 10000 + '\n')
    assert 'nesting deeper than' in str(err.value) and len(str(err.value)) < 200


def test_a_huge_unknown_key_or_value_is_not_echoed():
    doc = load_document(TINY)
    doc['k' * 50_000_000] = 1
    doc['rig'] = ['x' * 10_000_000]
    text = _refusal(doc)
    assert len(text) < 1000 and '…' in text and 'Extra inputs' in text


def test_non_utf8_config_names_file_and_byte_offset(tmp_path):
    path = tmp_path / 'latin1.yaml'
    path.write_bytes(b'rig: caf\xe9 rig\nshafts: []\n')
    with pytest.raises(InputFileError) as err:
        load_config(str(path))
    assert str(err.value) == (f'{path}: the rig config is not UTF-8 text: byte 0xe9 at offset '
                              '8 (line 1); save it as UTF-8')


def test_non_utf8_measured_csv_names_file_and_byte_offset(tmp_path):
    from rotor_model.measured import load_measured
    path = tmp_path / 'frf.csv'
    path.write_bytes(b'# kind: receptance\nfrequency Hz,real m/N,imag m/N\n1,2\xff,3\n')
    with pytest.raises(InputFileError, match=r'frf.csv: the FRF CSV is not UTF-8 text: byte '
                                             r'0xff at offset 53 \(line 3\)'):
        load_measured(str(path))


def test_devices_directories_and_oversize_files_are_not_read(tmp_path):
    with pytest.raises(InputFileError, match='/dev/zero: .*not a regular file'):
        load_config('/dev/zero')
    with pytest.raises(InputFileError, match='is a directory'):
        load_config(str(tmp_path))
    big = tmp_path / 'big.yaml'
    with open(big, 'wb') as fh:
        fh.truncate(MAX_CONFIG_BYTES + 1)   # sparse: nothing is written or read
    with pytest.raises(InputFileError, match=f'{MAX_CONFIG_BYTES + 1} bytes; at most'):
        load_config(str(big))


def test_nul_and_control_characters_are_one_line():
    with pytest.raises(ConfigError) as err:
        load_config('rig: a\x00b\nshafts: []\n')
    assert 'not valid YAML: character 6: #x0000' in str(err.value)
    assert '\n' not in str(err.value)


def test_every_refusal_type_is_a_rotor_model_error():
    for kind in (ConfigError, InputFileError, QuantityError, UsageError, WorkLimitError):
        assert issubclass(kind, RotorModelError) and issubclass(kind, ValueError)
    assert errors.echo('x' * 1000).endswith('…') and len(errors.echo('x' * 1000)) == 80


# -- CLI ----------------------------------------------------------------------------------------
def _refused(capsys, argv):
    """Run the CLI in-process: exit 2, one error line naming something, no traceback."""
    try:
        code = main(argv)
    except SystemExit as stop:      # argparse's own refusals
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert 'Traceback' not in err
    return err.strip().splitlines()[-1]


@pytest.mark.parametrize('argv, expected', [
    (['validate', '/dev/zero'], 'not a regular file'),
    (['modes', TINY, '--count', '100000'], 'above the limit of 10000'),
    (['modes', TINY, '--count', '16'], 'at most 15 (half the DOF)'),
    (['critical-speeds', TINY, '--count', '1000'], '30-DOF model'),
    (['campbell', TINY, '--plot', 'x.txt'], "'.txt'; allowed: .png, .pdf, .svg"),
    (['campbell', TINY, '--speeds', '0:6000:1e9'], 'not MIN:MAX:COUNT'),
    (['campbell', TINY, '--speeds', '0:6000:10000000'], 'above the limit of 100000 points'),
    (['campbell', TINY, '--speeds', 'nan:6000:5'], 'finite MIN and MAX'),
    (['frf', TINY, '--input', 'a@200 mm:y', '--output', 'mid_y', '--speed', 'inf'], 'finite'),
    (['frf', TINY, '--input', 'a@200 mm:y', '--output', 'mid_y', '--speed', '1e9'],
     'plausible speed'),
    (['frf', TINY, '--input', 'a@200 mm:y', '--output', 'mid_y', '--csv', '/proc/x.csv'],
     "cannot create '/proc/x.csv'"),
])
def test_cli_refuses_out_of_range_requests_in_one_line(capsys, argv, expected):
    assert expected in _refused(capsys, argv)


def test_cli_output_to_a_directory_is_refused_before_work(capsys, tmp_path):
    line = _refused(capsys, ['frf', TINY, '--input', 'a@200 mm:y', '--output', 'mid_y',
                             '--csv', str(tmp_path)])
    assert '--csv' in line and 'allowed: .csv' in line
    folder = tmp_path / 'out.csv'
    folder.mkdir()
    line = _refused(capsys, ['frf', TINY, '--input', 'a@200 mm:y', '--output', 'mid_y',
                             '--csv', str(folder)])
    assert 'is a directory' in line


def test_cli_work_estimates_are_in_the_message(capsys):
    line = _refused(capsys, ['campbell', EXAMPLE, '--speeds', '0:6000:100000'])
    assert 'campbell: about 3.84e+08 work units (100000 speeds x 16 modes x 240 DOF)' in line
    assert 'limit of 1e+07' in line
    line = _refused(capsys, ['frf', EXAMPLE, '--input', 'engine_block:z', '--output',
                             'engine_block:z', '--freqs', '1:500:99999'])
    assert 'frf: about 2.4e+07 work units (99999 frequencies x 240 DOF)' in line


def test_debug_shows_the_traceback_of_a_user_error(capsys):
    assert main(['--debug', 'validate', '/dev/zero']) == 2
    err = capsys.readouterr().err
    assert 'Traceback' in err and 'InputFileError' in err
    assert main(['validate', '/dev/zero', '--debug']) == 2
    assert 'Traceback' in capsys.readouterr().err


def test_unexpected_exceptions_are_not_hidden(monkeypatch):
    from rotor_model.commands import validate
    monkeypatch.setattr(validate, 'load_model', lambda path: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        main(['validate', TINY])


@pytest.mark.slow
def test_validate_dev_zero_from_a_shell_exits_2_in_one_line():
    proc = subprocess.run([sys.executable, '-m', 'rotor_model.cli', 'validate', '/dev/zero'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr
    assert proc.stderr.count('\n') == 1 and '/dev/zero' in proc.stderr
