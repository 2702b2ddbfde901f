"""
Cross-check against ROSS on Friswell's example 5.9.1 rotor (bench/ross_rotor.py).

The stored reference (test/data/ross_friswell_591.json, written by
``python bench/ross_rotor.py --write-reference``) holds ROSS 2.3.0's lowest
twelve non-rigid natural frequencies for both beam options, 6 and 24
elements, at 0 and 4000 rpm; our core must agree within 0.5 % always, and
name the whirl of every lateral mode at 4000 rpm as ROSS does. When ross is
importable the same comparison runs live against it too.
"""
import importlib.util
import json
import math
import pathlib

from helpers import Comparison, TOLERANCE_PCT
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
REFERENCE = ROOT / 'test' / 'data' / 'ross_friswell_591.json'


def ross_rotor_module():
    """Import bench/ross_rotor.py (bench/ is not a package)."""
    spec = importlib.util.spec_from_file_location('ross_rotor', ROOT / 'bench' / 'ross_rotor.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def reference_cases():
    """Return the stored ROSS cases (list of dicts, see bench/ross_rotor.reference)."""
    return json.loads(REFERENCE.read_text())['cases']


def case_id(case):
    """Readable pytest id of a reference case."""
    return f'{case["beam"]}-{case["elements"]}el-{case["speed_rpm"]:.0f}rpm'


def our_case(case):
    """Our lowest non-rigid frequencies (Hz), whirl and family for a reference case."""
    return ross_rotor_module().our_modes(case['config'], case['speed_rpm'] * math.pi / 30,
                                         count=len(case['frequency_hz']))


def validation_rows():
    """Comparisons with the stored ROSS values (24-element Timoshenko) for the README table."""
    rows = []
    version = json.loads(REFERENCE.read_text())['ross_version']
    for case in reference_cases():
        if case['beam'] != 'timoshenko' or case['elements'] != 24:
            continue
        ours, _, _ = our_case(case)
        for n in (0, 1, 2, 3):
            rows.append(Comparison(
                f'Friswell 5.9.1 rotor, mode {n + 1} @ {case["speed_rpm"]:.0f} rpm',
                f'ROSS {version}', case['frequency_hz'][n], ours[n],
                f'{case["elements"]} Timoshenko elements'))
    return rows


def assert_matches_ross(case, ours, whirl, family):
    """Every frequency within 0.5 %; above 0 rpm, lateral whirl as ROSS names it."""
    theirs = np.array(case['frequency_hz'])
    error_pct = 100 * np.abs(ours / theirs - 1)
    assert np.all(error_pct < TOLERANCE_PCT), f'{case_id(case)}: errors {error_pct} %'
    if case['speed_rpm'] > 0:
        labels = zip(case['whirl'], whirl, family)
        for n, (ross_whirl, our_whirl, our_family) in enumerate(labels):
            if ross_whirl in ('forward', 'backward'):
                assert (our_family, our_whirl) == ('lateral', ross_whirl), \
                    f'{case_id(case)} mode {n}: ROSS {ross_whirl}, ours {our_family} {our_whirl}'


@pytest.mark.slow
@pytest.mark.parametrize('case', reference_cases(), ids=case_id)
def test_against_stored_ross_reference(case):
    """Our core matches ROSS's stored frequencies within 0.5 %, whirl included."""
    ours, whirl, family = our_case(case)
    assert_matches_ross(case, ours, whirl, family)


def test_stored_configs_are_the_bench_rotor():
    """The configs in the reference file are what bench/ross_rotor.py builds today."""
    module = ross_rotor_module()
    for case in reference_cases():
        assert case['config'] == module.rig_config(case['elements'], case['beam'])


def test_disk_properties_are_friswell_appendix_1():
    """Disk 1 (280 mm x 70 mm, 50 mm bore): 32.59 kg, Ip 0.3296, Id 0.1781 kg*m^2 as in ROSS."""
    mass, polar, diametral = ross_rotor_module().disk_properties(0.28)
    assert (mass, polar, diametral) == pytest.approx((32.5897, 0.329564, 0.178089), rel=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize('beam', ('timoshenko', 'euler-bernoulli'))
def test_against_live_ross(beam):
    """With ross installed: live ROSS and our core agree within 0.5 % at 0 and 4000 rpm."""
    pytest.importorskip('ross')
    module = ross_rotor_module()
    elements = 6
    rotor = module.ross_rotor(elements, beam)
    for rpm in (0.0, 4000.0):
        theirs, their_whirl = module.ross_modes(rotor, rpm * math.pi / 30)
        case = {'beam': beam, 'elements': elements, 'speed_rpm': rpm,
                'frequency_hz': list(theirs), 'whirl': their_whirl}
        ours, whirl, family = module.our_modes(module.rig_config(elements, beam),
                                               rpm * math.pi / 30, count=len(theirs))
        assert_matches_ross(case, ours, whirl, family)
