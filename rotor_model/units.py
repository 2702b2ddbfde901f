"""
Quantities from configs and options: plain SI numbers or unit strings.

A unit string is read with a small grammar, never by evaluating an
expression (``10**10**10 m`` would otherwise exhaust memory)::

    quantity  := number [unit]              e.g. '120 mm', '2e8 N/m', '-3 deg'
    unit      := factor (('*' | '/' | ' ') factor)*
    factor    := (name | '1' | '(' unit ')') [('^' | '**') exponent]
    exponent  := integer with |exponent| <= MAX_EXPONENT

Names are looked up one at a time in pint's registry (prefixes allowed:
``mm``, ``GPa``, ``µm``). After conversion the number must be finite and,
for the dimensions in :data:`MAGNITUDE_LIMITS`, physically plausible.
"""
import functools
import math
import numbers
import re
from typing import Optional

import pint
from rotor_model.errors import echo, QuantityError

# The unit constants both packages share (one place for each fact).
NS = 1_000_000_000                      # ns per s: ROS stamps are integer nanoseconds
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)  # rpm per rad/s

UREG = pint.UnitRegistry()

MAX_TEXT = 200          # characters in a quantity string
MAX_EXPONENT = 6        # |n| in m^n
MAX_PARENS = 3          # nesting of parentheses in a unit
# Largest |value| in SI accepted for a target unit: far beyond any driveline, but small enough
# that element matrices (d^4, E*I/L^3) stay finite. Other units only need a finite value.
MAGNITUDE_LIMITS = {
    'm': (1e3, 'length'), 'kg': (1e6, 'mass'), 'kg*m^2': (1e6, 'inertia'),
    'Pa': (1e13, 'modulus or pressure'), 'kg/m^3': (1e5, 'density'),
    's': (1e7, 'time'), 'rad': (1e3, 'angle'), 'rad/s': (1e5, 'speed'),
    'rpm': (1e6, 'speed'), 'Hz': (1e7, 'frequency'),
    # Rigid supports are modelled as 1e20 N/m (the solver is checked to 1e34); 1e30 stays finite.
    'N/m': (1e30, 'stiffness'), 'N*m/rad': (1e30, 'angular stiffness'),
    'N*s/m': (1e10, 'damping'), 'N*m*s/rad': (1e9, 'angular damping'),
    'kg*m': (1e3, 'unbalance'), 'N*m': (1e9, 'torque'),
}

_NUMBER = re.compile(r'\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:inf|nan))',
                     re.IGNORECASE)
_TOKEN = re.compile(r'\s*(?:(\*\*|[*/^()])|([A-Za-z_µμΩ°%]+)|([+-]?\d+))')
_GRAMMAR = ('write a number and a unit made of names joined by *, / and ^ with small integer '
            'exponents, e.g. "1.5 {unit}"')


class _UnitSyntaxError(Exception):
    """Internal: the unit part of a quantity string does not follow the grammar."""


def _tokens(text):
    """Split the unit part of a quantity string into (operator, name, integer) triples."""
    pos, out = 0, []
    while text[pos:].strip():
        match = _TOKEN.match(text, pos)
        if match is None:
            raise _UnitSyntaxError(f'unexpected {text[pos:].strip()[:12]!r}')
        out.append(match.groups())
        pos = match.end()
    return out


class _UnitParser:
    """Recursive descent over the tokens of a unit; builds a pint Unit."""

    def __init__(self, tokens):
        self.tokens, self.i, self.depth = tokens, 0, 0

    def peek(self):
        return self.tokens[self.i] if self.i < len(self.tokens) else (None, None, None)

    def take(self):
        tok = self.peek()
        self.i += 1
        return tok

    def unit(self):
        result = self.factor()
        while True:
            op, name, integer = self.peek()
            if op in ('*', '/'):
                self.take()
                result = result * self.factor() if op == '*' else result / self.factor()
            elif op == '(' or name is not None or integer == '1':
                result = result * self.factor()     # 'N m' is N*m
            else:
                return result

    def factor(self):
        op, name, integer = self.take()
        if op == '(':
            self.depth += 1
            if self.depth > MAX_PARENS:
                raise _UnitSyntaxError(f'more than {MAX_PARENS} nested parentheses')
            base = self.unit()
            if self.take()[0] != ')':
                raise _UnitSyntaxError("a '(' is not closed")
            self.depth -= 1
        elif name is not None:
            try:
                base = UREG.Unit(name)
            except (pint.errors.PintError, AttributeError, ValueError, TypeError, KeyError,
                    IndexError):
                raise _UnitSyntaxError(f'unknown unit {name!r}') from None
        elif integer == '1':
            base = UREG.dimensionless
        elif integer is not None:
            raise _UnitSyntaxError(f'{integer!r} where a unit name is expected (numbers '
                                   'belong in front of the unit)')
        else:
            raise _UnitSyntaxError('a unit name is missing' if op is None else
                                   f'{op!r} where a unit name is expected')
        if self.peek()[0] in ('^', '**'):
            self.take()
            exponent = self.take()[2]
            if exponent is None or abs(int(exponent)) > MAX_EXPONENT:
                raise _UnitSyntaxError(f'exponents are integers from -{MAX_EXPONENT} to '
                                       f'{MAX_EXPONENT}')
            base = base ** int(exponent)
        return base


@functools.lru_cache(maxsize=4096)
def _parse_text(text):
    """Return (number, pint Unit or None) of a quantity string; _UnitSyntaxError if malformed."""
    if len(text) > MAX_TEXT:
        raise _UnitSyntaxError(f'longer than {MAX_TEXT} characters')
    match = _NUMBER.match(text)
    if match is None:
        raise _UnitSyntaxError('it does not start with a number')
    number = float(match.group(1))
    rest = text[match.end():]
    if not rest.strip():
        return number, None
    parser = _UnitParser(_tokens(rest))
    unit = parser.unit()
    if parser.i != len(parser.tokens):
        raise _UnitSyntaxError(f'unexpected {next(t for t in parser.peek() if t)!r}')
    return number, unit


@functools.lru_cache(maxsize=256)
def _target(unit):
    """Return (pint Unit, magnitude limit or None, what it measures) of a target unit."""
    target = UREG.Unit(unit)
    for name, (limit, what) in MAGNITUDE_LIMITS.items():
        if UREG.Unit(name) == target:
            return target, limit, what
    return target, None, ''


def parse_quantity(value: object, unit: str, path: str, limit: Optional[float] = None) -> float:
    """
    Return ``value`` converted to ``unit`` as a float.

    ``value`` is a number (taken as already in SI, i.e. in ``unit``) or a
    string such as ``'120 mm'``, ``'2e8 N/m'``, ``'3 deg'``, ``'6000 rpm'``.
    ``unit`` is the SI unit the model wants ('m', 'N/m', 'rad/s', ...).
    ``path`` names the config field in error messages. Raises
    :class:`QuantityError` (field, value, what is allowed) for a value that is
    not a quantity, has the wrong dimension, is not finite, or is larger than
    the plausible magnitude of :data:`MAGNITUDE_LIMITS` (``limit``, in
    ``unit``, replaces that bound; ``math.inf`` for a field that checks its
    own range).
    """
    target, table_limit, what = _target(unit)
    limit = table_limit if limit is None else limit
    if isinstance(value, bool) or value is None:
        raise QuantityError(f'{path}: {echo(value)} is not a quantity; '
                            f'give a number in {unit} or a string like "1.5 {unit}"')
    if isinstance(value, numbers.Real):
        number = float(value)
    elif isinstance(value, str):
        try:
            magnitude, given = _parse_text(value.strip())
        except _UnitSyntaxError as err:
            raise QuantityError(f'{path}: cannot read {echo(value)} as a quantity ({err}); '
                                + _GRAMMAR.format(unit=unit)) from None
        if given is None:
            number = magnitude
        else:
            try:
                number = float(UREG.Quantity(magnitude, given).to(target).magnitude)
            except pint.errors.DimensionalityError:
                raise QuantityError(
                    f'{path}: {echo(value)} has units of {given:~} but a quantity in '
                    f'{unit} (or convertible to it) is required') from None
            except OverflowError:
                number = math.inf
    else:
        raise QuantityError(f'{path}: {echo(value)} is not a quantity; '
                            f'give a number in {unit} or a string like "1.5 {unit}"')
    if not math.isfinite(number):
        raise QuantityError(f'{path}: {echo(value)} is not a finite number')
    if limit is not None and abs(number) > limit:
        given = f'{echo(value)} is {number:.3g} {unit}' if isinstance(value, str) else \
            f'{number:.3g} {unit} is'
        raise QuantityError(f'{path}: {given} beyond any plausible {what or "value"} '
                            f'(|value| <= {limit:g} {unit})')
    return number
