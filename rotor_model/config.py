"""
Rig configuration: the YAML contract, validated with pydantic v2.

Every quantity accepts a plain SI number or a unit string (parsed with pint);
after validation every quantity is a float in SI units (angles in rad, speeds
in rad/s). Errors name the path (``shafts[2].sections[0].outer_diameter``), the
value and what is allowed, as one :class:`ConfigError`.

Physically impossible rigs are refused here, not in the solvers: negative
direct stiffness or damping, a damping matrix that adds energy, a body
inertia that is not positive definite or breaks the triangle inequality of
principal moments, non-finite numbers, booleans where numbers belong, U-joint
angles the kinematics cannot represent, sensors on ground or on nothing, and
repeated names. The YAML reader (:func:`read_document`) is bounded: file size,
UTF-8, nesting depth, alias expansion and duplicate keys.
"""
import copy
import math
import os
from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    field_validator,
    model_validator,
    ValidationError,
)
from rotor_model.errors import ConfigError, echo, RotorModelError
from rotor_model.input_files import read_text
from rotor_model.ujoint import MAX_MISALIGNMENT
from rotor_model.units import parse_quantity
import yaml

DIRECTIONS = ('y', 'rz', 'z', 'ry', 'x', 'rx')
MAX_CONFIG_BYTES = 1 << 20    # a rig config file; the shipped ones are < 12 KB
MAX_YAML_DEPTH = 40           # nesting levels of a YAML document (a rig needs 6)
MAX_YAML_NODES = 200_000      # scalars + collections after alias expansion
PRINCIPAL_TOLERANCE = 1e-9    # relative slack of the principal-moment triangle inequality
# What load_config reads: a YAML path, YAML text (it has a newline) or a parsed mapping.
ConfigSource = Union[str, 'os.PathLike[str]', dict[str, Any]]


def _quantity(unit, limit=None):
    def convert(value):
        try:
            return parse_quantity(value, unit, 'value', limit)
        except RotorModelError as err:
            # pydantic adds the path; keep only what is wrong with the value.
            raise ValueError(str(err).split(': ', 1)[1]) from None
    return BeforeValidator(convert)


def _not_bool(value):
    # pydantic reads true as 1 and 1.0; a boolean where a number belongs is a typo.
    if isinstance(value, bool):
        raise ValueError(f'{value!r} is a boolean; a number is required')
    return value


def _misalignment(value):
    if abs(value) >= MAX_MISALIGNMENT:
        raise ValueError(f'{math.degrees(value):.6g} deg is outside the allowed range '
                         f'|angle| < {math.degrees(MAX_MISALIGNMENT):.0f} deg (a joint at '
                         '90 deg locks; real joints run below about 25 deg)')
    return value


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
# Any finite angle is read; the joint range is checked on the value in rad.
Misalignment = Annotated[float, AfterValidator(_misalignment), _quantity('rad', math.inf)]
Number = Annotated[float, BeforeValidator(_not_bool)]
Count = Annotated[int, BeforeValidator(_not_bool)]
Scale = Annotated[Number, Field(gt=0, le=1e6)]
Name = Annotated[str, Field(min_length=1)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra='forbid', frozen=False, allow_inf_nan=False)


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
    elements: Count = Field(default=1, ge=1, le=10000)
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
    speed_ratio: Number = Field(default=1.0, ge=-1e3, le=1e3)
    sections: list[Section] = Field(min_length=1)

    @property
    def length(self) -> float:
        """Shaft length in m, all sections."""
        return sum(s.length for s in self.sections)


class Disk(_Strict):
    """Rigid inertia at a shaft station."""

    name: Name
    at: str
    mass: Mass = Field(ge=0)
    polar_inertia: Inertia = Field(default=0.0, ge=0)
    diametral_inertia: Optional[Inertia] = Field(default=None, ge=0)

    @model_validator(mode='after')
    def _principal_moments(self):
        # A rigid disk's principal moments obey Ip = Ixx <= Iyy + Izz = 2 Id.
        if self.diametral_inertia is not None and self.polar_inertia > 2 * \
                self.diametral_inertia * (1 + PRINCIPAL_TOLERANCE):
            raise ValueError(f'polar_inertia {self.polar_inertia:.6g} kg*m^2 exceeds twice '
                             f'diametral_inertia {self.diametral_inertia:.6g} kg*m^2: no rigid '
                             'body has these principal moments (Ip <= 2 Id)')
        return self


class BearingStiffness(_Strict):
    """Support stiffness matrix terms (N/m, tilt/torsion N*m/rad); cross terms may be negative."""

    yy: Stiffness = Field(default=0.0, ge=0)
    zz: Stiffness = Field(default=0.0, ge=0)
    yz: Stiffness = 0.0
    zy: Stiffness = 0.0
    xx: Stiffness = Field(default=0.0, ge=0)
    tilt: AngularStiffness = Field(default=0.0, ge=0)
    torsion: AngularStiffness = Field(default=0.0, ge=0)


class BearingDamping(_Strict):
    """
    Support damping matrix terms (N*s/m, tilt/torsion N*m*s/rad).

    A damper dissipates: the direct terms are >= 0 and the symmetric part of
    [[yy, yz], [zy, zz]] is positive semi-definite.
    """

    yy: Damping = Field(default=0.0, ge=0)
    zz: Damping = Field(default=0.0, ge=0)
    yz: Damping = 0.0
    zy: Damping = 0.0
    xx: Damping = Field(default=0.0, ge=0)
    tilt: AngularDamping = Field(default=0.0, ge=0)
    torsion: AngularDamping = Field(default=0.0, ge=0)

    @model_validator(mode='after')
    def _dissipative(self):
        cross = 0.5 * (self.yz + self.zy)
        if cross * cross > self.yy * self.zz * (1 + PRINCIPAL_TOLERANCE):
            raise ValueError(f'cross damping (yz + zy)/2 = {cross:.6g} N*s/m exceeds '
                             f'sqrt(yy*zz) = {math.sqrt(self.yy * self.zz):.6g} N*s/m: this '
                             'damper would feed energy into the rotor')
        return self


class Bearing(_Strict):
    """Linear spring/damper from a shaft station to ground or to a rigid body."""

    name: Name
    at: str
    to: str = 'ground'
    k: BearingStiffness = Field(default_factory=BearingStiffness)
    stiffness_scale: Scale = 1.0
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

    name: Name
    between: list[str] = Field(min_length=2, max_length=2)
    model: str = 'explicit'
    stiffness: Optional[CouplingStiffness] = None
    stiffness_scale: Scale = 1.0
    damping: CouplingDamping = Field(default_factory=CouplingDamping)
    geometry: Optional[dict[str, Any]] = None
    material: Optional[str] = None
    misalignment_angle: Misalignment = 0.0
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

    name: Optional[Name] = None
    at: list[Length] = Field(min_length=3, max_length=3)
    model: str = 'explicit'
    stiffness: MountStiffness = Field(default_factory=MountStiffness)
    stiffness_scale: Scale = 1.0
    damping: MountDamping = Field(default_factory=MountDamping)
    geometry: Optional[dict[str, Any]] = None
    material: Optional[str] = None


class BodyInertia(_Strict):
    """
    Inertia tensor about the CG in rig axes (kg*m^2); xy, xz, yz are tensor entries.

    The tensor of a rigid body is positive definite and its principal moments
    obey the triangle inequality (each at most the sum of the other two).
    """

    xx: Inertia = Field(gt=0)
    yy: Inertia = Field(gt=0)
    zz: Inertia = Field(gt=0)
    xy: Inertia = 0.0
    xz: Inertia = 0.0
    yz: Inertia = 0.0

    def tensor(self) -> np.ndarray:
        """Return the symmetric 3x3 inertia matrix (kg*m^2), rows and columns x, y, z."""
        return np.array([[self.xx, self.xy, self.xz], [self.xy, self.yy, self.yz],
                         [self.xz, self.yz, self.zz]])

    @model_validator(mode='after')
    def _physical(self):
        principal = np.linalg.eigvalsh(self.tensor())
        text = ', '.join(f'{p:.6g}' for p in principal)
        if principal[0] <= 0:
            raise ValueError(f'the tensor is not positive definite (principal moments {text} '
                             'kg*m^2): reduce the products of inertia xy, xz, yz')
        if principal[2] > (principal[0] + principal[1]) * (1 + PRINCIPAL_TOLERANCE):
            raise ValueError(f'principal moments {text} kg*m^2 break the triangle inequality '
                             '(the largest must not exceed the sum of the other two): no '
                             'rigid body has this tensor')
        return self


class Body(_Strict):
    """A 6-DOF rigid body (engine block) on mounts."""

    name: str = Field(min_length=1, pattern=r'^[A-Za-z0-9_\-]+$')
    mass: Mass = Field(gt=0)
    center_of_gravity: list[Length] = Field(min_length=3, max_length=3)
    inertia: BodyInertia
    mounts: list[Mount] = Field(default_factory=list)

    @field_validator('mounts')
    @classmethod
    def _unique_mounts(cls, mounts):
        names = [m.name for m in mounts if m.name is not None]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f'mount names must be unique; repeated: {", ".join(dupes)}')
        return mounts


class Engine(_Strict):
    """Engine type, for the engine orders of the Campbell diagram."""

    cylinders: Count = Field(ge=1, le=32)
    strokes: Literal[2, 4] = 4
    # slider crank, firing, cylinder pressure: rotor_model.engine_excitation.EngineExcitation
    excitation: Optional[Any] = None

    @field_validator('excitation', mode='before')
    @classmethod
    def _excitation(cls, value):
        from rotor_model.engine_excitation import parse_excitation  # it builds on this module
        return None if value is None else parse_excitation(value)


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

    name: Name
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
    orders: Optional[list[Annotated[Number, Field(gt=0, le=1000)]]] = None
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
        shafts = {s.name for s in self.shafts}
        for i, sensor in enumerate(self.sensors):
            at_body = sensor.at in targets - {'ground'}
            if not at_body and ('@' not in sensor.at or
                                sensor.at.split('@', 1)[0].strip() not in shafts):
                raise ValueError(f'sensors[{i}].at: {echo(sensor.at)} is neither a body nor a '
                                 f'station shaft@position; bodies: {sorted(targets - {"ground"})}'
                                 f', shafts: {sorted(shafts)}')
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

    def shaft(self, name: str) -> Shaft:
        """Return the shaft called ``name``."""
        for shaft in self.shafts:
            if shaft.name == name:
                return shaft
        raise ConfigError(f'no shaft named {name!r}; shafts: {[s.name for s in self.shafts]}')

    def body(self, name: str) -> Body:
        """Return the rigid body called ``name``."""
        for body in self.bodies:
            if body.name == name:
                return body
        raise ConfigError(f'no body named {name!r}; bodies: {[b.name for b in self.bodies]}')

    def default_orders(self) -> list[float]:
        """Engine orders + 1X (+ 2X, 4X with misaligned U-joints), ascending."""
        orders = {1.0}
        if self.engine is not None:
            firing = self.engine.cylinders * 2.0 / self.engine.strokes
            orders.update(firing * h for h in (1, 2, 3, 4))
        if any(c.model == 'ujoint' for c in self.couplings):
            orders.update((2.0, 4.0))
        return sorted(orders)

    @property
    def analysis_orders(self) -> list[float]:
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
            # a key the user wrote (perhaps 50 MB of it) is echoed short
            name = str(part)
            text += ('.' if text else '') + (name if len(name) <= 40 else echo(name, 40))
    return text or '(top level)'


def _lookup(document, loc):
    node = document
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


class _BoundedLoader(yaml.SafeLoader):
    """
    SafeLoader that refuses, before building anything big, what a rig config never needs.

    Nesting deeper than MAX_YAML_DEPTH, a document that expands (through
    aliases) to more than MAX_YAML_NODES nodes or nests deeper than that, a
    recursive alias, and a key given twice in one mapping (plain PyYAML
    keeps the second silently). The expanded size and depth of each node are
    summed from its children as it is composed, so a 1 KB "billion laughs" is
    refused after a few hundred nodes, in bounded memory.
    """

    def __init__(self, text, label):
        super().__init__(text)
        self.label = label
        self._depth = 0
        self._extent = {}     # id(node) -> (expanded nodes, expanded depth), complete nodes

    def _refuse(self, mark, problem):
        raise ConfigError(f'{self.label}: line {mark.line + 1}: {problem}')

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            node = self.anchors.get(event.anchor)
            if node is not None and id(node) not in self._extent:
                self._refuse(event.start_mark, f'alias *{echo(event.anchor)} refers to a node '
                             'that contains it (a recursive document)')
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > MAX_YAML_DEPTH:
            self._refuse(self.peek_event().start_mark,
                         f'nesting deeper than {MAX_YAML_DEPTH} levels (a rig config needs '
                         'fewer than 10)')
        node = super().compose_node(parent, index)
        self._depth -= 1
        if isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        elif isinstance(node, yaml.SequenceNode):
            children = node.value
        else:
            children = []
        extents = [self._extent[id(c)] for c in children]
        size = 1 + sum(e[0] for e in extents)
        depth = 1 + max((e[1] for e in extents), default=0)
        if size > MAX_YAML_NODES:
            self._refuse(node.start_mark, f'the document expands to more than {MAX_YAML_NODES} '
                         'values (aliases repeating aliases?); a rig config has a few hundred')
        if depth > MAX_YAML_DEPTH:
            self._refuse(node.start_mark, f'aliases nest the document deeper than '
                         f'{MAX_YAML_DEPTH} levels')
        self._extent[id(node)] = (size, depth)
        return node

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == 'tag:yaml.org,2002:merge':
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    if key in seen:
                        self._refuse(key_node.start_mark, f'key {echo(key)} is given twice in '
                                     f'one mapping (first on line {seen[key]}); remove one')
                    seen[key] = key_node.start_mark.line + 1
                except TypeError:
                    continue   # an unhashable key: PyYAML's own error names it
        return super().construct_mapping(node, deep)


def _yaml_problem(err):
    """One line for a PyYAML error: where and what."""
    if isinstance(err, yaml.reader.ReaderError):
        return f'character {err.position}: #x{err.character:04x} is not allowed in YAML'
    mark = getattr(err, 'problem_mark', None)
    problem = getattr(err, 'problem', None) or getattr(err, 'reason', None) or str(err)
    if mark is not None:
        return f'line {mark.line + 1}, column {mark.column + 1}: {problem}'
    position = getattr(err, 'position', None)
    return f'character {position}: {problem}' if position is not None else problem


def parse_yaml(text: str, label: str) -> Any:
    """
    Return the document of YAML ``text`` read with :class:`_BoundedLoader`.

    For every YAML a user hands in (rig configs, tables): refusals are one
    :class:`ConfigError` starting with ``label`` (the file) and the line.
    """
    try:
        loader = _BoundedLoader(text, label)   # the reader checks characters already
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except yaml.YAMLError as err:
        raise ConfigError(f'{label}: not valid YAML: {_yaml_problem(err)}') from None


def read_document(source: ConfigSource) -> tuple[dict[str, Any], str]:
    """
    Return (raw rig mapping, label for messages) of a YAML path, YAML text or dict.

    A dict is deep-copied, so callers may edit the result freely. A file must
    be a regular UTF-8 file of at most MAX_CONFIG_BYTES; YAML text or files
    are read with :class:`_BoundedLoader` (depth, alias expansion, duplicate
    keys). Every refusal is a :class:`RotorModelError` naming the file.
    """
    if isinstance(source, dict):
        return copy.deepcopy(source), 'config'
    text = str(source)
    label = 'config'
    if '\n' not in text:
        label = text
        text = read_text(text, 'rig config', MAX_CONFIG_BYTES)
    elif len(text) > MAX_CONFIG_BYTES:
        raise ConfigError(f'{label}: the YAML text is {len(text)} characters; at most '
                          f'{MAX_CONFIG_BYTES} are read')
    document = parse_yaml(text, label)
    if not isinstance(document, dict):
        raise ConfigError(f'{label}: a rig config is a YAML mapping with keys rig, '
                          f'materials, shafts, ...; got {type(document).__name__}')
    return document, label


def load_document(source: ConfigSource) -> dict[str, Any]:
    """Return the raw rig mapping of a YAML path, YAML text or dict (a deep copy)."""
    return read_document(source)[0]


def load_config(source: ConfigSource) -> RigConfig:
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
            shown = f' = {echo(value)}' if value is not None and not isinstance(value, dict) \
                else ''
            # a check of the whole rig names its own field
            lines.append(f'  {where}{shown}: {message}' if e['loc'] else f'  {message}')
        raise ConfigError(f'{label}: invalid rig config:\n' + '\n'.join(lines)) from None
    return config


def dump_config(config: RigConfig) -> dict[str, Any]:
    """Return a plain dict (SI numbers) of ``config`` for YAML writing."""
    return config.model_dump(exclude_none=True)


def station_of(text: object, path: str) -> tuple[str, Union[str, float]]:
    """
    Split a station ``'shaft@120 mm'`` into (shaft name, position spec).

    The position spec is ``'start'``, ``'end'`` or a length in m (float,
    relative to the shaft's first node).
    """
    if not isinstance(text, str) or '@' not in text:
        raise ConfigError(f'{path}: {echo(text)} is not a station; write shaft@position, '
                          f'e.g. "xhd@120 mm", "xhd@start" or "xhd@end"')
    shaft, where = text.split('@', 1)
    where = where.strip()
    if where in ('start', 'end'):
        return shaft.strip(), where
    position = parse_quantity(where, 'm', path)
    if position < 0 or math.isnan(position):
        raise ConfigError(f'{path}: position {echo(where)} must be >= 0 from the shaft start')
    return shaft.strip(), position
