"""
Rig configuration: the YAML contract, validated with pydantic v2.

Every quantity accepts a plain SI number or a unit string (parsed with pint);
after validation every quantity is a float in SI units (angles in rad, speeds
in rad/s). Errors name the path (``shafts[2].sections[0].outer_diameter``), the
value and what is allowed, as one :class:`RotorModelError`.
"""
import copy
import math
import pathlib
from typing import Annotated, Any, Literal, Optional

from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, model_validator,
                      ValidationError)
from rotor_model.errors import RotorModelError
from rotor_model.units import parse_quantity
import yaml

DIRECTIONS = ('y', 'rz', 'z', 'ry', 'x', 'rx')


def _quantity(unit):
    def convert(value):
        try:
            return parse_quantity(value, unit, 'value')
        except RotorModelError as err:
            # pydantic adds the path; keep only what is wrong with the value.
            raise ValueError(str(err).split(': ', 1)[1]) from None
    return BeforeValidator(convert)


Length = Annotated[float, _quantity('m')]
Mass = Annotated[float, _quantity('kg')]
Inertia = Annotated[float, _quantity('kg*m^2')]
Pressure = Annotated[float, _quantity('Pa')]
Density = Annotated[float, _quantity('kg/m^3')]
Time = Annotated[float, _quantity('s')]
Angle = Annotated[float, _quantity('rad')]
Speed = Annotated[float, _quantity('rad/s')]
Stiffness = Annotated[float, _quantity('N/m')]
AngularStiffness = Annotated[float, _quantity('N*m/rad')]
Damping = Annotated[float, _quantity('N*s/m')]
AngularDamping = Annotated[float, _quantity('N*m*s/rad')]


class _Strict(BaseModel):
    model_config = ConfigDict(extra='forbid', frozen=False)


class Material(_Strict):
    """Isotropic material; ``internal_damping`` is ξ_s of eq. 2 (s)."""

    E: Pressure = Field(gt=0)
    G: Pressure = Field(gt=0)
    density: Density = Field(gt=0)
    internal_damping: Time = Field(default=0.0, ge=0)


class Layer(_Strict):
    """One concentric tube of a multilayer section."""

    outer_diameter: Length = Field(gt=0)
    inner_diameter: Length = Field(default=0.0, ge=0)
    material: str

    @model_validator(mode='after')
    def _tube(self):
        if self.inner_diameter >= self.outer_diameter:
            raise ValueError(f'inner_diameter {self.inner_diameter} m must be smaller than '
                             f'outer_diameter {self.outer_diameter} m')
        return self


class Section(_Strict):
    """Uniform length of shaft: one tube, or concentric ``layers``."""

    length: Length = Field(gt=0)
    outer_diameter: Optional[Length] = Field(default=None, gt=0)
    inner_diameter: Length = Field(default=0.0, ge=0)
    elements: int = Field(default=1, ge=1, le=10000)
    material: Optional[str] = None
    layers: Optional[list[Layer]] = None

    @model_validator(mode='after')
    def _geometry(self):
        if self.layers:
            if self.outer_diameter is not None:
                raise ValueError('give either outer_diameter/inner_diameter or layers, not both')
        else:
            if self.outer_diameter is None:
                raise ValueError('outer_diameter is required (or give layers)')
            if self.inner_diameter >= self.outer_diameter:
                raise ValueError(f'inner_diameter {self.inner_diameter} m must be smaller than '
                                 f'outer_diameter {self.outer_diameter} m')
        return self


class Shaft(_Strict):
    """A shaft along the rig x axis; nodes at section ends and stations."""

    name: str = Field(min_length=1, pattern=r'^[A-Za-z0-9_\-]+$')
    material: Optional[str] = None
    beam: Literal['euler-bernoulli', 'timoshenko'] = 'euler-bernoulli'
    start: Optional[Length] = None
    speed_ratio: float = 1.0
    sections: list[Section] = Field(min_length=1)

    @property
    def length(self):
        """Shaft length in m, all sections."""
        return sum(s.length for s in self.sections)


class Disk(_Strict):
    """Rigid inertia at a shaft station."""

    name: str
    at: str
    mass: Mass = Field(ge=0)
    polar_inertia: Inertia = Field(default=0.0, ge=0)
    diametral_inertia: Optional[Inertia] = Field(default=None, ge=0)


class BearingStiffness(_Strict):
    """Support stiffness matrix terms (N/m, tilt/torsion N*m/rad)."""

    yy: Stiffness = 0.0
    zz: Stiffness = 0.0
    yz: Stiffness = 0.0
    zy: Stiffness = 0.0
    xx: Stiffness = 0.0
    tilt: AngularStiffness = 0.0
    torsion: AngularStiffness = 0.0


class BearingDamping(_Strict):
    """Support damping matrix terms (N*s/m, tilt/torsion N*m*s/rad)."""

    yy: Damping = 0.0
    zz: Damping = 0.0
    yz: Damping = 0.0
    zy: Damping = 0.0
    xx: Damping = 0.0
    tilt: AngularDamping = 0.0
    torsion: AngularDamping = 0.0


class Bearing(_Strict):
    """Linear spring/damper from a shaft station to ground or to a rigid body."""

    name: str
    at: str
    to: str = 'ground'
    k: BearingStiffness = Field(default_factory=BearingStiffness)
    stiffness_scale: float = Field(default=1.0, gt=0)
    c: BearingDamping = Field(default_factory=BearingDamping)


class CouplingStiffness(_Strict):
    """Lumped coupling stiffness (N/m, N*m/rad)."""

    torsional: AngularStiffness = Field(default=0.0, ge=0)
    radial: Stiffness = Field(default=0.0, ge=0)
    angular: AngularStiffness = Field(default=0.0, ge=0)
    axial: Stiffness = Field(default=0.0, ge=0)


class CouplingDamping(_Strict):
    """Lumped coupling damping (N*s/m, N*m*s/rad)."""

    torsional: AngularDamping = Field(default=0.0, ge=0)
    radial: Damping = Field(default=0.0, ge=0)
    angular: AngularDamping = Field(default=0.0, ge=0)
    axial: Damping = Field(default=0.0, ge=0)


class Coupling(_Strict):
    """
    Lumped 6-DOF spring (and damper) joining two shaft stations.

    ``model: explicit`` takes ``stiffness``; other models derive it from
    ``geometry`` and ``material`` (rotor_model.components). U-joints carry
    their misalignment angle and phase (rad).
    """

    name: str
    between: list[str] = Field(min_length=2, max_length=2)
    model: str = 'explicit'
    stiffness: Optional[CouplingStiffness] = None
    stiffness_scale: float = Field(default=1.0, gt=0)
    damping: CouplingDamping = Field(default_factory=CouplingDamping)
    geometry: Optional[dict[str, Any]] = None
    material: Optional[str] = None
    misalignment_angle: Angle = 0.0
    phase: Angle = 0.0

    @model_validator(mode='after')
    def _stiffness_source(self):
        if self.model == 'explicit' and self.stiffness is None:
            raise ValueError('model explicit needs stiffness: {torsional, radial, angular, axial}')
        return self


class MountStiffness(_Strict):
    """Mount stiffness along/about the rig axes (N/m, N*m/rad)."""

    x: Stiffness = Field(default=0.0, ge=0)
    y: Stiffness = Field(default=0.0, ge=0)
    z: Stiffness = Field(default=0.0, ge=0)
    rx: AngularStiffness = Field(default=0.0, ge=0)
    ry: AngularStiffness = Field(default=0.0, ge=0)
    rz: AngularStiffness = Field(default=0.0, ge=0)


class MountDamping(_Strict):
    """Mount damping along/about the rig axes (N*s/m, N*m*s/rad)."""

    x: Damping = Field(default=0.0, ge=0)
    y: Damping = Field(default=0.0, ge=0)
    z: Damping = Field(default=0.0, ge=0)
    rx: AngularDamping = Field(default=0.0, ge=0)
    ry: AngularDamping = Field(default=0.0, ge=0)
    rz: AngularDamping = Field(default=0.0, ge=0)


class Mount(_Strict):
    """Spring/damper from a point of a rigid body (rig frame) to ground."""

    name: Optional[str] = None
    at: list[Length] = Field(min_length=3, max_length=3)
    model: str = 'explicit'
    stiffness: MountStiffness = Field(default_factory=MountStiffness)
    stiffness_scale: float = Field(default=1.0, gt=0)
    damping: MountDamping = Field(default_factory=MountDamping)
    geometry: Optional[dict[str, Any]] = None
    material: Optional[str] = None


class BodyInertia(_Strict):
    """Inertia tensor about the CG in rig axes (kg*m^2); xy, xz, yz are tensor entries."""

    xx: Inertia = Field(ge=0)
    yy: Inertia = Field(ge=0)
    zz: Inertia = Field(ge=0)
    xy: Inertia = 0.0
    xz: Inertia = 0.0
    yz: Inertia = 0.0


class Body(_Strict):
    """A 6-DOF rigid body (engine block) on mounts."""

    name: str = Field(min_length=1, pattern=r'^[A-Za-z0-9_\-]+$')
    mass: Mass = Field(gt=0)
    center_of_gravity: list[Length] = Field(min_length=3, max_length=3)
    inertia: BodyInertia
    mounts: list[Mount] = Field(default_factory=list)


class Engine(_Strict):
    """Engine type, for the engine orders of the Campbell diagram."""

    cylinders: int = Field(ge=1, le=32)
    strokes: Literal[2, 4] = 4


class OperatingRange(_Strict):
    """Continuous operating speed range of the reference shaft (rad/s)."""

    min: Speed = Field(ge=0)  # noqa: A003 (the config key)
    max: Speed = Field(gt=0)  # noqa: A003

    @model_validator(mode='after')
    def _ordered(self):
        if self.min >= self.max:
            raise ValueError(f'min {self.min:.6g} rad/s must be below max {self.max:.6g} rad/s')
        return self


class Unbalance(_Strict):
    """A rotating unbalance m*e (kg*m) at a shaft station, with phase (rad)."""

    at: str
    me: Annotated[float, _quantity('kg*m')] = Field(gt=0)
    phase: Angle = 0.0


class Sensor(_Strict):
    """
    A transducer at a shaft station or on a rigid body, along one DOF direction.

    On a body (``at`` its name) it measures at the CG, or at ``point``
    ([x, y, z] in rig coordinates, like a mount's ``at``): the point moves
    with the body as u + θ × r (r = point − CG), so an accelerometer on the
    block's face also sees its pitch and yaw.
    """

    name: str
    at: str
    direction: Literal['x', 'y', 'z', 'rx', 'ry', 'rz']
    point: Optional[list[Length]] = Field(default=None, min_length=3, max_length=3)
    unbalance: list[Unbalance] = Field(default_factory=list)


class RigConfig(_Strict):
    """A whole rig: the document one YAML file holds."""

    rig: str = 'rig'
    materials: dict[str, Material] = Field(default_factory=dict)
    shafts: list[Shaft] = Field(default_factory=list)
    disks: list[Disk] = Field(default_factory=list)
    bearings: list[Bearing] = Field(default_factory=list)
    couplings: list[Coupling] = Field(default_factory=list)
    bodies: list[Body] = Field(default_factory=list)
    engine: Optional[Engine] = None
    operating_range: Optional[OperatingRange] = None
    orders: Optional[list[Annotated[float, Field(gt=0)]]] = None
    sensors: list[Sensor] = Field(default_factory=list)

    @model_validator(mode='after')
    def _references(self):
        if not self.shafts and not self.bodies:
            raise ValueError('a rig needs at least one shaft or one body')
        for kind in ('shafts', 'bodies', 'disks', 'bearings', 'couplings', 'sensors'):
            names = [item.name for item in getattr(self, kind)]
            dupes = sorted({n for n in names if names.count(n) > 1})
            if dupes:
                raise ValueError(f'{kind}: names must be unique; repeated: {", ".join(dupes)}')
        for i, shaft in enumerate(self.shafts):
            for j, section in enumerate(shaft.sections):
                for name in self._materials_of(shaft, section):
                    if name is None:
                        raise ValueError(f'shafts[{i}].sections[{j}]: no material; set '
                                         f'shafts[{i}].material or the section material')
                    if name not in self.materials:
                        raise ValueError(f'shafts[{i}].sections[{j}]: material {name!r} is not '
                                         f'defined; known: {sorted(self.materials)}')
        targets = {'ground'} | {b.name for b in self.bodies}
        for i, bearing in enumerate(self.bearings):
            if bearing.to not in targets:
                raise ValueError(f'bearings[{i}].to: {bearing.to!r} is neither ground nor a body; '
                                 f'allowed: {sorted(targets)}')
        for i, coupling in enumerate(self.couplings):
            if coupling.material is not None and coupling.material not in self.materials:
                raise ValueError(f'couplings[{i}].material: {coupling.material!r} is not defined')
        for i, sensor in enumerate(self.sensors):
            if sensor.point is not None and sensor.at not in targets - {'ground'}:
                raise ValueError(f'sensors[{i}].point: only a sensor on a rigid body has a '
                                 f'point; at={sensor.at!r} is not a body (bodies: '
                                 f'{sorted(targets - {"ground"})})')
        return self

    @staticmethod
    def _materials_of(shaft, section):
        if section.layers:
            return [layer.material for layer in section.layers]
        return [section.material or shaft.material]

    def shaft(self, name):
        """Return the shaft called ``name``."""
        for shaft in self.shafts:
            if shaft.name == name:
                return shaft
        raise RotorModelError(f'no shaft named {name!r}; shafts: {[s.name for s in self.shafts]}')

    def body(self, name):
        """Return the rigid body called ``name``."""
        for body in self.bodies:
            if body.name == name:
                return body
        raise RotorModelError(f'no body named {name!r}; bodies: {[b.name for b in self.bodies]}')

    def default_orders(self):
        """Engine orders + 1X (+ 2X, 4X with misaligned U-joints), ascending."""
        orders = {1.0}
        if self.engine is not None:
            firing = self.engine.cylinders * 2.0 / self.engine.strokes
            orders.update(firing * h for h in (1, 2, 3, 4))
        if any(c.model == 'ujoint' for c in self.couplings):
            orders.update((2.0, 4.0))
        return sorted(orders)

    @property
    def analysis_orders(self):
        """Orders of the Campbell diagram: configured or default."""
        return list(self.orders) if self.orders else self.default_orders()


def _format_location(loc):
    text = ''
    for part in loc:
        if isinstance(part, int):
            text += f'[{part}]'
        elif part in ('function-after', 'function-before') or part.startswith('function-'):
            continue
        else:
            text += ('.' if text else '') + str(part)
    return text or '(top level)'


def _lookup(document, loc):
    node = document
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def read_document(source):
    """
    Return (raw rig mapping, label for messages) of a YAML path, YAML text or dict.

    A dict is deep-copied, so callers may edit the result freely.
    """
    if isinstance(source, dict):
        return copy.deepcopy(source), 'config'
    text = str(source)
    label = 'config'
    if '\n' not in text:
        label = text
        try:
            text = pathlib.Path(text).read_text()
        except OSError as err:
            raise RotorModelError(f'{label}: cannot read the rig config ({err.strerror})') \
                from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise RotorModelError(f'{label}: not valid YAML: {err}') from None
    if not isinstance(document, dict):
        raise RotorModelError(f'{label}: a rig config is a YAML mapping with keys rig, '
                              f'materials, shafts, ...; got {type(document).__name__}')
    return document, label


def load_document(source):
    """Return the raw rig mapping of a YAML path, YAML text or dict (a deep copy)."""
    return read_document(source)[0]


def load_config(source):
    """
    Read and validate a rig config.

    ``source`` is a path to a YAML file, a YAML string containing a newline,
    or an already-parsed dict. Returns a :class:`RigConfig` whose quantities
    are SI floats. Raises :class:`RotorModelError` listing every problem.
    """
    document, label = read_document(source)
    try:
        config = RigConfig.model_validate(document)
    except ValidationError as err:
        lines = []
        for e in err.errors():
            where = _format_location(e['loc'])
            value = _lookup(document, [p for p in e['loc'] if not str(p).startswith('function')])
            message = e['msg'].removeprefix('Value error, ')
            shown = f' = {value!r}' if value is not None and not isinstance(value, dict) else ''
            lines.append(f'  {where}{shown}: {message}')
        raise RotorModelError(f'{label}: invalid rig config:\n' + '\n'.join(lines)) from None
    return config


def dump_config(config):
    """Return a plain dict (SI numbers) of ``config`` for YAML writing."""
    return config.model_dump(exclude_none=True)


def station_of(text, path):
    """
    Split a station ``'shaft@120 mm'`` into (shaft name, position spec).

    The position spec is ``'start'``, ``'end'`` or a length in m (float,
    relative to the shaft's first node).
    """
    if not isinstance(text, str) or '@' not in text:
        raise RotorModelError(f'{path}: {text!r} is not a station; write shaft@position, '
                              f'e.g. "xhd@120 mm", "xhd@start" or "xhd@end"')
    shaft, where = text.split('@', 1)
    where = where.strip()
    if where in ('start', 'end'):
        return shaft.strip(), where
    position = parse_quantity(where, 'm', path)
    if position < 0 or math.isnan(position):
        raise RotorModelError(f'{path}: position {where!r} must be >= 0 from the shaft start')
    return shaft.strip(), position
