"""Quantities from configs: plain SI numbers or unit strings parsed with pint."""
import functools
import math
import numbers

import pint

from rotor_model.errors import RotorModelError

UREG = pint.UnitRegistry()


@functools.lru_cache(maxsize=8192)
def _parse_text(text):
    # pint's parser costs ~1 ms a string and sweeps rebuild the same config many times.
    return UREG.Quantity(text)


def parse_quantity(value, unit, path):
    """
    Return ``value`` converted to ``unit`` as a float.

    ``value`` is a number (taken as already in SI, i.e. in ``unit``) or a
    string such as ``'120 mm'``, ``'2e8 N/m'``, ``'3 deg'``, ``'6000 rpm'``.
    ``unit`` is the SI unit the model wants ('m', 'N/m', 'rad/s', ...).
    ``path`` names the config field in error messages.
    """
    if isinstance(value, bool) or value is None:
        raise RotorModelError(f'{path}: {value!r} is not a quantity; '
                              f'give a number in {unit} or a string like "1.5 {unit}"')
    if isinstance(value, numbers.Real):
        number = float(value)
    elif isinstance(value, str):
        try:
            quantity = _parse_text(value.strip())
        except (pint.errors.PintError, ValueError, TypeError, AttributeError,
                SyntaxError, KeyError) as err:
            raise RotorModelError(f'{path}: cannot read {value!r} as a quantity ({err}); '
                                  f'write e.g. "1.5 {unit}"') from None
        if not isinstance(quantity, pint.Quantity):
            number = float(quantity)
        elif quantity.dimensionless and not UREG.Quantity(1, unit).dimensionless:
            number = float(quantity.magnitude)
        else:
            try:
                number = float(quantity.to(unit).magnitude)
            except pint.errors.DimensionalityError:
                raise RotorModelError(
                    f'{path}: {value!r} has units of {quantity.units:~} but a quantity in '
                    f'{unit} (or convertible to it) is required') from None
    else:
        raise RotorModelError(f'{path}: {value!r} is not a quantity; '
                              f'give a number in {unit} or a string like "1.5 {unit}"')
    if not math.isfinite(number):
        raise RotorModelError(f'{path}: {value!r} is not a finite number')
    return number
