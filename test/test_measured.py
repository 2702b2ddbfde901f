"""Measured FRF import: UFF 58 and CSV round trips, unit conversion, clear errors."""
import os

import numpy as np
import pytest
import pyuff
from rotor_model.errors import RotorModelError
from rotor_model.measured import (
    load_measured,
    MeasuredFRF,
    overlap_mask,
    read_csv,
    read_uff,
    select,
    write_csv,
    write_uff,
)

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data')
G_N = 9.80665


def sdof(freq_hz):
    """Receptance (m/N) of a 10 kg, 1 MN/m, 2 % damped oscillator."""
    w = 2 * np.pi * freq_hz
    return 1 / (1e6 - 10 * w ** 2 + 1j * 2 * 0.02 * np.sqrt(1e7) * w)


def write_raw_58(path, x, data, **fields):
    """Write one dataset 58 with pyuff, fields overriding an accelerance FRF header."""
    header = {'binary': 0, 'id1': 'test', 'func_type': 4, 'rsp_node': 1, 'rsp_dir': 3,
              'ref_node': 2, 'ref_dir': 3, 'rsp_ent_name': 'pb_z', 'ref_ent_name': 'hammer',
              'abscissa_spec_data_type': 18, 'abscissa_axis_units_lab': 'Hz',
              'ordinate_spec_data_type': 12, 'ordinate_axis_units_lab': 'g',
              'orddenom_spec_data_type': 13, 'orddenom_axis_units_lab': 'N',
              'data': data, 'x': x}
    header.update(fields)
    pyuff.UFF(str(path)).write_sets([pyuff.prepare_58(**header)], mode='overwrite')


def test_uff_and_csv_round_trip_in_si(tmp_path):
    """Written UFF 58 and CSV read back with labels, kind and values (1e-9)."""
    f = np.linspace(2.0, 400.0, 300)
    acc = MeasuredFRF(f, -(2 * np.pi * f) ** 2 * sdof(f), 'accelerance', 'engine_block_z',
                      'pb@30 mm:y', '')
    rec = MeasuredFRF(f, sdof(f), 'receptance', 'pb_y', 'pb@30 mm:y', '')
    write_uff(tmp_path / 'two.uff', [acc, rec])
    back = read_uff(tmp_path / 'two.uff')
    assert [b.output for b in back] == ['engine_block_z', 'pb_y']
    assert [b.kind for b in back] == ['accelerance', 'receptance']
    assert back[0].reference == 'pb@30 mm:y'
    np.testing.assert_allclose(back[0].values, acc.values, rtol=1e-9)
    np.testing.assert_allclose(back[1].frequency_hz, f, rtol=1e-5)
    write_csv(tmp_path / 'acc.csv', acc)
    csv = load_measured(tmp_path / 'acc.csv')[0]
    assert (csv.kind, csv.output) == ('accelerance', 'engine_block_z')
    np.testing.assert_allclose(csv.values, acc.values, rtol=1e-8)
    assert select(back, ['pb_y'])[0] is back[1]
    write_csv(tmp_path / 'both.csv', back)
    both = read_csv(tmp_path / 'both.csv')
    assert [b.output for b in both] == ['engine_block_z', 'pb_y']
    np.testing.assert_allclose(both[1].values, rec.values, rtol=1e-8)


def test_uff_units_converted_g_per_newton(tmp_path):
    """An accelerance labelled g/N (accelerometer convention) is converted to m/s²/N."""
    f = np.linspace(5.0, 100.0, 50)
    values = -(2 * np.pi * f) ** 2 * sdof(f) / G_N
    write_raw_58(tmp_path / 'g.uff', f, values)
    frf = read_uff(tmp_path / 'g.uff')[0]
    assert frf.kind == 'accelerance' and frf.output == 'pb_z' and frf.reference == 'hammer'
    np.testing.assert_allclose(frf.values, values * G_N, rtol=1e-9)


def test_csv_magnitude_phase_in_mm_per_newton(tmp_path):
    """Magnitude/phase in mm/N and degrees become complex m/N; kind from the unit."""
    f = np.linspace(5.0, 100.0, 40)
    h = sdof(f)
    lines = ['# output: pb_y', 'frequency [Hz], magnitude [mm/N], phase [deg]']
    lines += [f'{a:.10g}, {abs(b) * 1e3:.12e}, {np.degrees(np.angle(b)):.12f}'
              for a, b in zip(f, h)]
    (tmp_path / 'mp.csv').write_text('\n'.join(lines) + '\n')
    frf, = read_csv(tmp_path / 'mp.csv')
    assert frf.kind == 'receptance' and frf.output == 'pb_y'
    np.testing.assert_allclose(frf.values, h, rtol=1e-9)


@pytest.mark.parametrize('fields, message', [
    ({'func_type': 1}, 'function type 1'),
    ({'abscissa_spec_data_type': 17}, 'abscissa'),
    ({'ordinate_axis_units_lab': 'm'}, 'not a unit of kind accelerance'),
    ({'ordinate_spec_data_type': 0, 'ordinate_axis_units_lab': 'NONE'}, 'neither'),
    ({'abscissa_axis_units_lab': 's'}, 'frequency unit'),
])
def test_uff_header_errors(tmp_path, fields, message):
    """Wrong function/abscissa type, unit mismatch, missing kind: errors name the problem."""
    f = np.linspace(5.0, 100.0, 20)
    write_raw_58(tmp_path / 'bad.uff', f, sdof(f), **fields)
    with pytest.raises(RotorModelError, match=message):
        read_uff(tmp_path / 'bad.uff')


def test_uff_real_ordinate_and_garbage_file(tmp_path):
    """A real-valued ordinate and a non-UFF file are rejected with the file name."""
    f = np.linspace(5.0, 100.0, 20)
    write_raw_58(tmp_path / 'real.uff', f, np.abs(sdof(f)))
    with pytest.raises(RotorModelError, match='real'):
        read_uff(tmp_path / 'real.uff')
    (tmp_path / 'junk.uff').write_text('this is not\na universal file\n')
    with pytest.raises(RotorModelError, match='junk.uff'):
        read_uff(tmp_path / 'junk.uff')


@pytest.mark.parametrize('text, message', [
    ('frequency [Hz], real [m/N]\n1, 2\n', 'columns must be'),
    ('frequency [Hz], real [m/N], imag [m/N]\n1, 2\n', '2 values'),
    ('frequency [Hz], real [m/N], imag [m/N]\n1,1,1\n3,1,1\n2,1,1\n', 'increase strictly'),
    ('frequency [Hz], real [N], imag [N]\n1,1,1\n2,1,1\n3,1,1\n', 'none of the FRF units'),
    ('# kind: mobility\nfrequency [Hz], real [m/N], imag [m/N]\n1,1,1\n2,1,1\n3,1,1\n',
     'receptance but the mobility'),
    ('frequency [Hz], real, imag\n1,1,1\n2,1,1\n3,1,1\n', 'kind'),
    ('frequency [s], real [m/N], imag [m/N]\n1,1,1\n2,1,1\n3,1,1\n', 'frequency unit'),
    ('frequency [Hz], real [m/N], imag [m/N]\n1,x,1\n', 'not a number'),
])
def test_csv_errors(tmp_path, text, message):
    """Malformed CSV files and unit/kind mismatches raise errors naming the cause."""
    (tmp_path / 'bad.csv').write_text(text)
    with pytest.raises(RotorModelError, match=message):
        read_csv(tmp_path / 'bad.csv')


def test_grid_overlap_and_selection_errors():
    """Non-overlapping grids and missing outputs are reported with ranges and labels."""
    f = np.linspace(10.0, 200.0, 50)
    assert overlap_mask(f, 50.0, 100.0).sum() == np.sum((f >= 50) & (f <= 100))
    with pytest.raises(RotorModelError, match='does not overlap'):
        overlap_mask(f, 300.0, 500.0)
    frfs = [MeasuredFRF(f, sdof(f), 'receptance', name, 'x', '') for name in ('a', 'b')]
    with pytest.raises(RotorModelError, match='no FRF for output'):
        select(frfs, ['c'])
    with pytest.raises(RotorModelError, match='extension'):
        load_measured(os.path.join(DATA, 'nothing.txt'))
