"""
Print the README 'Validation' table from the numbers the validation tests measure.

Each test module under test/ (test_validation_*.py, test_ross_crosscheck.py)
exposes ``validation_rows()``, computed by the same functions its tests
assert on; this script imports them and prints one markdown table: case,
closed form or peer value, our value, error %, mesh.
"""
import importlib
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODULES = ('test_validation_beams', 'test_validation_torsion_axial', 'test_validation_bodies',
           'test_validation_jeffcott', 'test_ross_crosscheck')


def rows():
    """Return every Comparison row of the validation modules, in table order."""
    sys.path.insert(0, os.path.join(ROOT, 'test'))
    found = []
    for name in MODULES:
        found += importlib.import_module(name).validation_rows()
    return found


def markdown(comparisons):
    """Return the markdown table (str) of a list of Comparison rows."""
    lines = ['| Case | Reference | Reference value | Ours | Error % | Mesh |',
             '| --- | --- | ---: | ---: | ---: | --- |']
    for c in comparisons:
        lines.append(f'| {c.case} | {c.reference} | {c.expected:.6g} {c.unit} | '
                     f'{c.measured:.6g} {c.unit} | {c.error_pct:+.4f} | {c.mesh} |')
    return '\n'.join(lines)


def main():
    """Print the table on stdout."""
    print(markdown(rows()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
