"""
Measured frequency response functions: Universal File dataset 58 and CSV.

Every FRF is returned in SI (receptance m/N, mobility m/s/N, accelerance
m/s²/N) on a frequency axis in Hz, whatever units the file declares.

UFF 58 (pyuff): the function type must be 4 (FRF); the ordinate specific
data type (8 displacement, 11 velocity, 12 acceleration) over the
denominator type 13 (excitation force) gives the kind; unit labels, when
present, are converted with pint and must match that kind. A response is
labelled by ID line 4 ``response <name>`` when present (how
:func:`write_uff` stores sensor names, longer than the 10-character
entity name field), else the response entity name, else ``NODE:±DIR``.

CSV: ``#`` lines are comments or ``# key: value`` metadata (``input``,
``output``, ``kind``); the first other line is the header, naming the
columns with units in brackets::

    # output: pb_y
    # input: pb@30 mm:y
    frequency [Hz], real [m/s^2/N], imag [m/s^2/N]

or ``frequency [Hz], magnitude [m/N], phase [deg]``; several outputs as
``frequency [Hz], pb_y.real [m/N], pb_y.imag [m/N], block_z.real [m/N], ...``.
Without units the values are SI and ``# kind:`` says which FRF they are.
"""
from dataclasses import dataclass
import io
import os
import re
from typing import Iterable, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike
from rotor_model.errors import RotorModelError
from rotor_model.forced import FRF_KINDS, FRF_UNITS
from rotor_model.input_files import MAX_TABLE_BYTES, read_text
from rotor_model.units import parse_quantity

UFF_KIND = {8: 'receptance', 11: 'mobility', 12: 'accelerance'}
UFF_SPEC = {kind: code for code, kind in UFF_KIND.items()}
UFF_DIRECTIONS = {1: 'X', 2: 'Y', 3: 'Z', 4: 'RX', 5: 'RY', 6: 'RZ'}
FREQUENCY_UNITS = {'hz': 1.0, 'khz': 1e3, 'cpm': 1 / 60, 'rpm': 1 / 60,
                   'rad/s': 1 / (2 * np.pi)}
PHASE_UNITS = {'deg': np.pi / 180, 'degree': np.pi / 180, 'rad': 1.0}
# Accelerometer labels: 'g' is the gram to pint, standard gravity to a test engineer.
GRAVITY_LABELS = {'g': 'g_n', 'gs': 'g_n', "g's": 'g_n'}
Path = Union[str, 'os.PathLike[str]']


@dataclass
class MeasuredFRF:
    """
    One measured FRF in SI.

    ``frequency_hz`` (n,) strictly increasing; ``values`` complex (n,)
    in the SI unit of ``kind``; ``output``/``reference`` the response and
    excitation (hammer) labels; ``source`` the file it came from.
    """

    frequency_hz: np.ndarray
    values: np.ndarray
    kind: str
    output: str
    reference: str
    source: str


def _check_grid(freq, values, where):
    if freq.size < 3:
        raise RotorModelError(
            f'{where}: an FRF needs at least 3 frequency points, got {freq.size}')
    if not (np.all(np.isfinite(freq)) and np.all(np.isfinite(values))):
        raise RotorModelError(f'{where}: frequencies and values must be finite numbers')
    if np.any(np.diff(freq) <= 0):
        bad = int(np.argmax(np.diff(freq) <= 0))
        raise RotorModelError(
            f'{where}: frequencies must increase strictly; {freq[bad + 1]:g} Hz follows '
            f'{freq[bad]:g} Hz')
    if freq[0] < 0:
        raise RotorModelError(f'{where}: negative frequency {freq[0]:g} Hz')


def _unit_factor(label, kind, where):
    """SI factor for an FRF unit label, checking it is the unit of ``kind``."""
    parts = [p.strip() for p in label.split('/')]
    parts[0] = GRAVITY_LABELS.get(parts[0].lower(), parts[0])
    text = '/'.join(parts)
    try:
        return parse_quantity(f'1 {text}', FRF_UNITS[kind], where)
    except RotorModelError as err:
        raise RotorModelError(
            f'{where}: unit {label!r} is not a unit of kind {kind} ({FRF_UNITS[kind]} or '
            f'equivalent): {err}') from err


def kind_of_unit(label: str, where: str) -> str:
    """FRF kind whose SI unit has the dimension of ``label``."""
    for kind in FRF_KINDS:
        try:
            _unit_factor(label, kind, where)
        except RotorModelError:
            continue
        return kind
    raise RotorModelError(
        f'{where}: unit {label!r} is none of the FRF units '
        f'{", ".join(FRF_UNITS.values())} (or their multiples: mm/N, g/N, in/s/lbf, ...)')


def frequency_factor(label: str, where: str) -> float:
    """Factor taking a frequency in unit ``label`` to Hz."""
    key = label.strip().lower().replace(' ', '')
    if key not in FREQUENCY_UNITS:
        raise RotorModelError(
            f'{where}: frequency unit {label!r} is not one of Hz, kHz, rad/s, rpm, cpm')
    return FREQUENCY_UNITS[key]


def _label(text):
    text = str(text).strip()
    return '' if text.upper() == 'NONE' else text


def _uff_dof_label(node, direction):
    sign = '-' if direction < 0 else '+'
    return f'{node}:{sign}{UFF_DIRECTIONS.get(abs(direction), abs(direction))}'


def _uff_frf(dset, path, number):
    where = f'{path} (dataset 58 #{number})'
    if dset.get('func_type') != 4:
        raise RotorModelError(
            f'{where}: function type {dset.get("func_type")} is not 4 (frequency response '
            'function)')
    abscissa = dset.get('abscissa_spec_data_type', 0)
    if abscissa not in (0, 18):
        raise RotorModelError(
            f'{where}: abscissa specific data type {abscissa} is not 18 (frequency)')
    freq_label = _label(dset.get('abscissa_axis_units_lab', '')) or 'Hz'
    freq = np.asarray(dset['x'], dtype=float) * frequency_factor(freq_label, where)
    values = np.asarray(dset['data'])
    if not np.iscomplexobj(values):
        raise RotorModelError(f'{where}: ordinate is real; an FRF must be complex')
    kind = UFF_KIND.get(dset.get('ordinate_spec_data_type', 0))
    denominator = dset.get('orddenom_spec_data_type', 0)
    if denominator not in (0, 13):
        raise RotorModelError(
            f'{where}: ordinate denominator type {denominator} is not 13 (excitation force)')
    numerator_unit = _label(dset.get('ordinate_axis_units_lab', ''))
    denominator_unit = _label(dset.get('orddenom_axis_units_lab', '')) or 'N'
    if numerator_unit:
        unit = f'{numerator_unit}/{denominator_unit}'
        kind = kind or kind_of_unit(unit, where)
        values = values * _unit_factor(unit, kind, where)
    elif kind is None:
        raise RotorModelError(
            f'{where}: neither the ordinate data type (8, 11, 12) nor a unit label says '
            'whether this is a receptance, mobility or accelerance')
    _check_grid(freq, values, where)
    id4 = _label(dset.get('id4', ''))
    id5 = _label(dset.get('id5', ''))
    output = id4[len('response '):].strip() if id4.startswith('response ') else (
        _label(dset.get('rsp_ent_name', '')) or
        _uff_dof_label(dset.get('rsp_node', 0), dset.get('rsp_dir', 0)))
    inp = id5[len('reference '):].strip() if id5.startswith('reference ') else (
        _label(dset.get('ref_ent_name', '')) or
        _uff_dof_label(dset.get('ref_node', 0), dset.get('ref_dir', 0)))
    return MeasuredFRF(freq, values.astype(complex), kind, output, inp, str(path))


def read_uff(path: Path) -> list[MeasuredFRF]:
    """Every FRF (dataset 58, function type 4) of a Universal File, in SI."""
    import pyuff
    if not os.path.isfile(path):
        raise RotorModelError(f'measured file {path!r} does not exist')
    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
        numbers = [i for i, t in enumerate(types) if int(t) == 58]
        sets = [uff.read_sets(i) for i in numbers]
    except RotorModelError:
        raise
    except Exception as err:  # pyuff raises bare Exception, ValueError, IndexError...
        raise RotorModelError(f'{path}: not a readable Universal File ({err})') from err
    if not sets:
        raise RotorModelError(
            f'{path}: no dataset 58 (function at nodal DOF) found; dataset types present: '
            f'{sorted({int(t) for t in types})}')
    return [_uff_frf(dset, path, n) for n, dset in zip(numbers, sets)]


def write_uff(path: Path, frfs: Iterable[MeasuredFRF],
              description: str = 'rotor_model FRF') -> None:
    """
    Write FRFs as ASCII dataset 58 records (SI units, labels in ID lines 4/5).

    frfs: sequence of :class:`MeasuredFRF`; overwrites ``path``.
    """
    import pyuff
    sets = []
    for n, f in enumerate(frfs):
        sets.append(pyuff.prepare_58(
            binary=0, id1=description, id2='NONE', id3='NONE',
            id4=f'response {f.output}', id5=f'reference {f.reference}',
            func_type=4, ver_num=0, load_case_id=0,
            rsp_ent_name=f.output[:10], rsp_node=n + 1, rsp_dir=0,
            ref_ent_name=f.reference[:10], ref_node=0, ref_dir=0,
            abscissa_spec_data_type=18, abscissa_axis_units_lab='Hz',
            ordinate_spec_data_type=UFF_SPEC[f.kind],
            ordinate_axis_units_lab=FRF_UNITS[f.kind].rsplit('/', 1)[0],
            orddenom_spec_data_type=13, orddenom_axis_units_lab='N',
            data=np.asarray(f.values, dtype=complex), x=np.asarray(f.frequency_hz, dtype=float)))
    if os.path.exists(path):
        os.remove(path)
    pyuff.UFF(str(path)).write_sets(sets, mode='add')


_COLUMN = re.compile(r'^\s*(?:([^\s\[\],.]+)\.)?([A-Za-z_]+)\s*(?:\[([^\]]*)\])?\s*$')
_VALUE_PAIRS = (('real', 'imag'), ('magnitude', 'phase'))


def _csv_header(line, where):
    """Parse the header: list of (output or '', quantity, unit)."""
    columns = []
    for text in line.split(','):
        match = _COLUMN.match(text)
        if not match:
            raise RotorModelError(
                f'{where}: header column {text.strip()!r} is not [OUTPUT.]NAME [UNIT]')
        columns.append((match.group(1) or '', match.group(2).lower(),
                        (match.group(3) or '').strip()))
    return columns


def _csv_rows(path):
    meta, header, rows = {}, None, []
    with io.StringIO(read_text(str(path), 'FRF CSV', MAX_TABLE_BYTES)) as fh:
        for number, raw in enumerate(fh, start=1):
            line = raw.strip()
            if not line:
                continue
            if line.startswith('#'):
                key, sep, value = line[1:].partition(':')
                if sep:
                    meta[key.strip().lower()] = value.strip()
                continue
            if header is None:
                header = _csv_header(line, f'{path}:{number}')
                continue
            cells = line.split(',')
            if len(cells) != len(header):
                raise RotorModelError(
                    f'{path}:{number}: {len(cells)} values, the header has {len(header)}')
            try:
                rows.append([float(c) for c in cells])
            except ValueError as err:
                raise RotorModelError(f'{path}:{number}: not a number ({err})') from err
    if header is None:
        raise RotorModelError(f'{path}: empty file (no header line)')
    return meta, header, np.array(rows, dtype=float).reshape(-1, len(header))


def _csv_values(path, columns, data):
    """Complex values and their unit from one output's value columns."""
    for first, second in _VALUE_PAIRS:
        if first in columns and second in columns:
            a, unit_a = data[:, columns[first][0]], columns[first][1]
            b, unit_b = data[:, columns[second][0]], columns[second][1]
            if first == 'real':
                if unit_a != unit_b:
                    raise RotorModelError(
                        f'{path}: real [{unit_a}] and imag [{unit_b}] differ in unit')
                return a + 1j * b, unit_a
            phase_unit = (unit_b or 'deg').lower()
            if phase_unit not in PHASE_UNITS:
                raise RotorModelError(f'{path}: phase unit {phase_unit!r} is not deg or rad')
            return a * np.exp(1j * b * PHASE_UNITS[phase_unit]), unit_a
    raise RotorModelError(
        f'{path}: columns must be frequency, real, imag or frequency, magnitude, phase '
        f'(per output OUTPUT.real, OUTPUT.imag; found {", ".join(sorted(columns))})')


def _csv_kind(path, unit, declared_kinds):
    declared_kinds = [k for k in declared_kinds if k is not None]
    for declared in declared_kinds:
        if declared not in FRF_KINDS:
            raise RotorModelError(
                f'{path}: kind {declared!r} is not one of {", ".join(FRF_KINDS)}')
    if unit:
        unit_kind = kind_of_unit(unit, path)
        for declared in declared_kinds:
            if declared != unit_kind:
                raise RotorModelError(
                    f'{path}: unit {unit!r} is a {unit_kind} but the {declared} was expected')
        return unit_kind, _unit_factor(unit, unit_kind, path)
    if not declared_kinds:
        raise RotorModelError(
            f'{path}: give units in the header (real [m/s^2/N]) or a "# kind:" line')
    return declared_kinds[0], 1.0


def read_csv(path: Path, kind: Optional[str] = None) -> list[MeasuredFRF]:
    """
    Read the FRFs of a CSV file (format in the module docstring), in SI.

    Columns ``real, imag`` (or ``magnitude, phase``) hold one FRF labelled
    by ``# output:``; ``NAME.real, NAME.imag`` pairs hold one FRF per
    output NAME (as ``rotor-model frf --csv`` writes). ``kind`` asserts
    the FRF kind, or gives it when the file has no units. Returns a list
    of :class:`MeasuredFRF`.
    """
    if not os.path.isfile(path):
        raise RotorModelError(f'measured file {path!r} does not exist')
    meta, header, data = _csv_rows(path)
    freq_col = next((i for i, (out, name, _) in enumerate(header)
                     if not out and name in ('frequency', 'frequency_hz', 'freq')), None)
    if freq_col is None:
        raise RotorModelError(f'{path}: no frequency column (header: '
                              f'{", ".join(".".join(filter(None, h[:2])) for h in header)})')
    freq_unit = header[freq_col][2] or 'Hz'
    freq = data[:, freq_col] * frequency_factor(freq_unit, f'{path}: frequency column')
    per_output = {}
    for i, (out, name, unit) in enumerate(header):
        if i != freq_col:
            per_output.setdefault(out, {})[name] = (i, unit)
    frfs = []
    for out, columns in per_output.items():
        values, unit = _csv_values(path, columns, data)
        frf_kind, factor = _csv_kind(path, unit, (meta.get('kind'), kind))
        values = values * factor
        _check_grid(freq, values, path)
        frfs.append(MeasuredFRF(freq, values.astype(complex), frf_kind,
                                out or meta.get('output', ''), meta.get('input', ''), str(path)))
    if not frfs:
        raise RotorModelError(f'{path}: no value columns besides frequency')
    return frfs


def write_csv(path: Path, frfs: Union[MeasuredFRF, Iterable[MeasuredFRF]]) -> None:
    """
    Write FRFs on one frequency grid as CSV in SI (format of :func:`read_csv`).

    frfs: one :class:`MeasuredFRF` (``real, imag`` columns) or a list
    (``OUTPUT.real, OUTPUT.imag`` per FRF).
    """
    single = isinstance(frfs, MeasuredFRF)
    frfs = [frfs] if isinstance(frfs, MeasuredFRF) else list(frfs)
    first = frfs[0]
    for f in frfs[1:]:
        if f.frequency_hz.shape != first.frequency_hz.shape or \
                not np.allclose(f.frequency_hz, first.frequency_hz):
            raise RotorModelError('write_csv: FRFs on different frequency grids')
    with open(path, 'w', encoding='utf-8') as fh:
        if single:
            fh.write(f'# output: {first.output}\n')
        fh.write(f'# input: {first.reference}\n# kind: {first.kind}\n')
        names = [''] if single else [f'{f.output}.' for f in frfs]
        unit = FRF_UNITS[first.kind]
        columns = [f'{n}{q} [{unit}]' for n in names for q in ('real', 'imag')]
        fh.write(', '.join(['frequency [Hz]'] + columns) + '\n')
        parts = [part for f in frfs for part in (f.values.real, f.values.imag)]
        table = np.column_stack([first.frequency_hz] + parts)
        for row in table:
            fh.write(', '.join([f'{row[0]:.9g}'] + [f'{v:.9e}' for v in row[1:]]) + '\n')


def load_measured(path: Path, kind: Optional[str] = None) -> list[MeasuredFRF]:
    """Read the FRFs of a .uff/.unv (dataset 58) or .csv file: list of MeasuredFRF."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext in ('.uff', '.unv'):
        frfs = read_uff(path)
        if kind is not None:
            for f in frfs:
                if f.kind != kind:
                    raise RotorModelError(f'{path}: FRF {f.output} is a {f.kind}, not a {kind}')
        return frfs
    if ext == '.csv':
        return read_csv(path, kind)
    raise RotorModelError(f'measured file {path!r}: extension {ext!r} is not .uff, .unv or .csv')


def select(frfs: Sequence[MeasuredFRF], outputs: Sequence[str]) -> list[MeasuredFRF]:
    """
    Pick the measured FRF for each requested output label, in order.

    A file holding a single FRF matches a single requested output even
    when its label differs (many test systems label by node number).
    """
    by_label = {f.output: f for f in frfs}
    if len(frfs) == 1 and len(outputs) == 1 and outputs[0] not in by_label:
        return [frfs[0]]
    missing = [o for o in outputs if o not in by_label]
    if missing:
        raise RotorModelError(
            f'measured file has no FRF for output(s) {", ".join(missing)}; it holds '
            f'{", ".join(sorted(by_label)) or "none"}')
    return [by_label[o] for o in outputs]


def overlap_mask(frequency_hz: ArrayLike, f_min_hz: float, f_max_hz: float,
                 where: str = 'measured FRF') -> np.ndarray:
    """
    Boolean mask of the points of ``frequency_hz`` inside [f_min, f_max].

    Raises when the two ranges do not overlap in at least 3 points.
    """
    freq = np.asarray(frequency_hz, dtype=float)
    mask = (freq >= f_min_hz) & (freq <= f_max_hz)
    if mask.sum() < 3:
        raise RotorModelError(
            f'{where}: its grid {freq[0]:g}-{freq[-1]:g} Hz does not overlap the requested '
            f'{f_min_hz:g}-{f_max_hz:g} Hz (needs at least 3 common points)')
    return mask
