"""
Config → sparse global matrices with a named DOF map (report eqs. 1-3).

Shaft nodes sit at section ends and at every station the config names
(disks, bearings, couplings, sensors, extra stations), so a station inside an
element splits it. Rigid bodies add 6 DOF at their CG. Only the reference speed
is an input: each shaft's gyroscopic and circulatory terms are scaled by its
``speed_ratio`` and folded into ``G`` and ``Krd`` per rad/s of reference speed.
"""
from dataclasses import dataclass, field
from typing import Iterable, TYPE_CHECKING

import numpy as np
from rotor_model import components, elements
from rotor_model.config import DIRECTIONS, station_of
from rotor_model.errors import RotorModelError
import scipy.sparse as sp

if TYPE_CHECKING:
    from rotor_model.config import RigConfig

_POSITION_TOL = 1e-9
_FAMILY_OF_DIRECTION = {'y': 'lateral', 'rz': 'lateral', 'z': 'lateral', 'ry': 'lateral',
                        'x': 'axial', 'rx': 'torsional'}


class DofMap:
    """Name every DOF: ``'<shaft>@<x local, m>:<dir>'`` or ``'<body>:<dir>'``."""

    def __init__(self, names: Iterable[str]) -> None:
        """Build from the ordered list of DOF names."""
        self.names = list(names)
        self._index = {name: i for i, name in enumerate(self.names)}

    def index(self, name: str) -> int:
        """Global index of DOF ``name``."""
        try:
            return self._index[name]
        except KeyError:
            raise RotorModelError(f'no DOF named {name!r}') from None

    def __len__(self) -> int:
        """Return the number of DOF."""
        return len(self.names)


@dataclass
class _Builder:
    ndof: int
    rows: list = field(default_factory=list)
    cols: list = field(default_factory=list)
    vals: list = field(default_factory=list)

    def add(self, dofs, block):
        dofs = np.asarray(dofs)
        r, c = np.meshgrid(dofs, dofs, indexing='ij')
        self.rows.append(r.ravel())
        self.cols.append(c.ravel())
        self.vals.append(np.asarray(block, dtype=float).ravel())

    def matrix(self):
        if not self.rows:
            return sp.csr_matrix((self.ndof, self.ndof))
        m = sp.coo_matrix((np.concatenate(self.vals),
                           (np.concatenate(self.rows), np.concatenate(self.cols))),
                          shape=(self.ndof, self.ndof)).tocsr()
        m.eliminate_zeros()
        return m


def _fmt(x):
    return f'{x:.6g}'


class RotorModel:
    """
    Assembled FE model of a rig.

    Attributes: ``config``, ``ndof``, ``dofs`` (DofMap), sparse CSR ``M``,
    ``C`` (dampers + rotating-frame damping), ``K``, ``G`` and ``Krd`` per rad/s
    of reference speed, ``family_of_dof`` (ndof,) in lateral/torsional/axial/
    body, ``node_x`` (n_nodes,) global axial position (m), ``node_shaft``.
    """

    def __init__(self, config: 'RigConfig', extra_stations: Iterable[str] = ()) -> None:
        """Mesh and assemble ``config`` (a RigConfig), adding ``extra_stations`` as nodes."""
        self.config = config
        components.check_gear_speed_ratios(config)
        self._mesh(extra_stations)
        self._assemble()

    # -- mesh ---------------------------------------------------------------
    def _resolve(self, shaft_name, where, path):
        try:
            shaft = self.config.shaft(shaft_name)
        except RotorModelError as err:
            raise RotorModelError(f'{path}: {err}') from None
        if where == 'start':
            return shaft, 0.0
        if where == 'end':
            return shaft, shaft.length
        if where > shaft.length + _POSITION_TOL:
            raise RotorModelError(f'{path}: position {where:.6g} m is beyond the end of shaft '
                                  f'{shaft.name!r} (length {shaft.length:.6g} m)')
        return shaft, where

    def _stations(self, extra_stations):
        cfg = self.config
        found = []
        for i, d in enumerate(cfg.disks):
            found.append((d.at, f'disks[{i}].at'))
        for i, b in enumerate(cfg.bearings):
            found.append((b.at, f'bearings[{i}].at'))
        for i, c in enumerate(cfg.couplings):
            found += [(s, f'couplings[{i}].between[{j}]') for j, s in enumerate(c.between)]
        for i, s in enumerate(cfg.sensors):
            if '@' in s.at:
                found.append((s.at, f'sensors[{i}].at'))
            for j, u in enumerate(s.unbalance):
                found.append((u.at, f'sensors[{i}].unbalance[{j}].at'))
        found += [(s, f'station {s!r}') for s in extra_stations]
        return found

    def _mesh(self, extra_stations):
        cfg = self.config
        per_shaft = {s.name: [] for s in cfg.shafts}
        for text, path in self._stations(extra_stations):
            shaft_name, where = station_of(text, path)
            shaft, x = self._resolve(shaft_name, where, path)
            per_shaft[shaft.name].append(x)
        self.node_x, self.node_shaft, self._node_local = [], [], []
        self._shaft_nodes = {}
        self._elements = []
        names, families = [], []
        x0 = 0.0
        cache = {}
        for shaft in cfg.shafts:
            start = x0 if shaft.start is None else shaft.start
            edges, owners = [0.0], []
            for k, section in enumerate(shaft.sections):
                a = edges[-1]
                edges += list(a + section.length * np.arange(1, section.elements + 1)
                              / section.elements)
                owners += [k] * section.elements
            points = np.array(edges)
            for x in per_shaft[shaft.name]:
                if np.min(np.abs(points - x)) > _POSITION_TOL * max(1.0, shaft.length):
                    points = np.sort(np.append(points, x))
            first = len(self.node_x)
            self._shaft_nodes[shaft.name] = (first, points)
            for x in points:
                self.node_x.append(start + x)
                self.node_shaft.append(shaft.name)
                self._node_local.append(x)
                names += [f'{shaft.name}@{_fmt(x)}:{d}' for d in DIRECTIONS]
                families += [_FAMILY_OF_DIRECTION[d] for d in DIRECTIONS]
            section_ends = np.cumsum([s.length for s in shaft.sections])
            for j in range(len(points) - 1):
                mid = 0.5 * (points[j] + points[j + 1])
                k = int(np.searchsorted(section_ends, mid))
                section = shaft.sections[min(k, len(shaft.sections) - 1)]
                length = points[j + 1] - points[j]
                for tube in self._tubes(shaft, section):
                    key = (round(length, 12), tube, shaft.beam)
                    if key not in cache:
                        cache[key] = elements.ShaftElement(length, tube,
                                                           shaft.beam == 'timoshenko')
                    self._elements.append((first + j, shaft.speed_ratio, cache[key]))
            x0 = start + shaft.length
        self.n_shaft_nodes = len(self.node_x)
        self._body_base = {}
        for body in cfg.bodies:
            self._body_base[body.name] = len(names)
            names += [f'{body.name}:{d}' for d in DIRECTIONS]
            families += ['body'] * 6
        self.node_x = np.array(self.node_x)
        self.dofs = DofMap(names)
        self.ndof = len(names)
        self.family_of_dof = np.array(families)

    def _tubes(self, shaft, section):
        cfg = self.config
        layers = section.layers or [None]
        tubes = []
        for layer in layers:
            if layer is None:
                material = cfg.materials[section.material or shaft.material]
                do, di = section.outer_diameter, section.inner_diameter
            else:
                material = cfg.materials[layer.material]
                do, di = layer.outer_diameter, layer.inner_diameter
            tubes.append(elements.Tube(material.E, material.G, material.density,
                                       material.internal_damping, do, di))
        return tubes

    # -- stations and DOF -----------------------------------------------------
    def node_of(self, station: str, path: str = 'station') -> int:
        """Global node index of a shaft station string (must be a mesh node)."""
        shaft_name, where = station_of(station, path)
        shaft, x = self._resolve(shaft_name, where, path)
        first, points = self._shaft_nodes[shaft.name]
        j = int(np.argmin(np.abs(points - x)))
        if abs(points[j] - x) > _POSITION_TOL * max(1.0, shaft.length):
            raise RotorModelError(f'{path}: {station!r} is not a node of the model; nearest node '
                                  f'is {shaft.name}@{points[j]:.6g} m (build the model with it '
                                  f'as an extra station)')
        return first + j

    def dof(self, station: str, direction: str) -> int:
        """
        Global DOF index at a shaft station or a body's CG, along ``direction``.

        ``station``: ``'shaft@120 mm'``/``'shaft@start'``/``'shaft@end'`` or a
        body name; ``direction`` one of x, y, z, rx, ry, rz.
        """
        if direction not in DIRECTIONS:
            raise RotorModelError(f'direction {direction!r} is not one of {list(DIRECTIONS)}')
        if station in self._body_base:
            return self._body_base[station] + DIRECTIONS.index(direction)
        return 6 * self.node_of(station) + DIRECTIONS.index(direction)

    def _node_dofs(self, node):
        return np.arange(6 * node, 6 * node + 6)

    def _body_dofs(self, name):
        base = self._body_base[name]
        return np.arange(base, base + 6)

    @property
    def sensor_names(self) -> list[str]:
        """Names of the configured sensors."""
        return [s.name for s in self.config.sensors]

    def sensor_probe(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (dofs (k,) int, weights (k,)): sensor ``name`` reads sum(weights * q[dofs]).

        A sensor at a shaft station or a body's CG is one DOF (weight 1); one
        at a ``point`` of a body reads that point's motion u + θ × r along its
        direction (r = point − CG, m), a combination of the body's six DOF.
        """
        for i, s in enumerate(self.config.sensors):
            if s.name != name:
                continue
            if s.at not in self._body_base:
                return np.array([6 * self.node_of(s.at, f'sensors[{i}].at') +
                                 DIRECTIONS.index(s.direction)]), np.ones(1)
            body = self.config.body(s.at)
            offset = np.zeros(3) if s.point is None else \
                np.array(s.point) - np.array(body.center_of_gravity)
            row = elements.rigid_point_map(offset)[DIRECTIONS.index(s.direction)]
            used = np.flatnonzero(row)
            return self._body_base[s.at] + used, row[used]
        raise RotorModelError(f'no sensor named {name!r}; sensors: {self.sensor_names}')

    def sensor_dof(self, name: str) -> int:
        """Global DOF index that sensor ``name`` measures (one DOF: not a body point)."""
        dofs, weights = self.sensor_probe(name)
        if dofs.size != 1 or weights[0] != 1.0:
            raise RotorModelError(f'sensor {name!r} is at a point of a rigid body: it reads a '
                                  'combination of DOF (use sensor_probe)')
        return int(dofs[0])

    # -- assembly -------------------------------------------------------------
    def _assemble(self):
        cfg = self.config
        n = self.ndof
        m, c, k, g, krd = (_Builder(n) for _ in range(5))
        for node, ratio, el in self._elements:
            dofs = np.arange(6 * node, 6 * node + 12)
            m.add(dofs, el.mass)
            k.add(dofs, el.stiffness)
            if el.tube.internal_damping > 0:
                c.add(dofs, el.internal_damping)
                krd.add(dofs, ratio * el.circulatory)
            g.add(dofs, ratio * el.gyroscopic)
        for i, d in enumerate(cfg.disks):
            node = self.node_of(d.at, f'disks[{i}].at')
            ratio = cfg.shaft(self.node_shaft[node]).speed_ratio
            diametral = d.diametral_inertia if d.diametral_inertia is not None \
                else 0.5 * d.polar_inertia
            disk = elements.DiskElement(d.mass, d.polar_inertia, diametral)
            m.add(self._node_dofs(node), disk.mass)
            g.add(self._node_dofs(node), ratio * disk.gyroscopic)
        for i, b in enumerate(cfg.bearings):
            node = self.node_of(b.at, f'bearings[{i}].at')
            kb = b.stiffness_scale * elements.bearing_matrix(b.k)
            cb = elements.bearing_matrix(b.c)
            if b.to == 'ground':
                k.add(self._node_dofs(node), kb)
                c.add(self._node_dofs(node), cb)
            else:
                body = next(x for x in cfg.bodies if x.name == b.to)
                point = np.array([self.node_x[node], 0.0, 0.0])
                t = elements.rigid_point_map(point - np.array(body.center_of_gravity))
                link = np.hstack([np.eye(6), -t])
                dofs = np.concatenate([self._node_dofs(node), self._body_dofs(body.name)])
                k.add(dofs, link.T @ kb @ link)
                c.add(dofs, link.T @ cb @ link)
        for i, cp in enumerate(cfg.couplings):
            a = self.node_of(cp.between[0], f'couplings[{i}].between[0]')
            b = self.node_of(cp.between[1], f'couplings[{i}].between[1]')
            if a == b:
                raise RotorModelError(f'couplings[{i}].between: both ends are the same node')
            dofs = np.concatenate([self._node_dofs(a), self._node_dofs(b)])
            k.add(dofs, cp.stiffness_scale * self._coupling_stiffness(cp, i))
            c.add(dofs, elements.two_node(elements.coupling_diagonal(cp.damping)))
        for body in cfg.bodies:
            dofs = self._body_dofs(body.name)
            m.add(dofs, elements.body_mass(body.mass, body.inertia))
            for j, mount in enumerate(body.mounts):
                t = elements.rigid_point_map(np.array(mount.at) - np.array(body.center_of_gravity))
                km = mount.stiffness_scale * self._mount_stiffness(
                    mount, f'bodies[{body.name}].mounts[{j}]')
                k.add(dofs, t.T @ km @ t)
                c.add(dofs, t.T @ elements.mount_diagonal(mount.damping) @ t)
        self.M, self.C, self.K, self.G, self.Krd = (b.matrix() for b in (m, c, k, g, krd))

    def _coupling_stiffness(self, coupling, index):
        if coupling.model == 'explicit':
            return elements.two_node(elements.coupling_diagonal(coupling.stiffness))
        return components.coupling_matrix(coupling, self.config.materials,
                                          f'couplings[{index}] {coupling.name}')

    def _mount_stiffness(self, mount, path):
        if mount.model == 'explicit':
            return elements.mount_diagonal(mount.stiffness)
        return components.mount_matrix(mount, self.config.materials, path)

    # -- system ---------------------------------------------------------------
    def system(self, speed: float) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        """
        Return (M, C + Ω G, K + Ω K_rd) at reference speed ``speed`` (rad/s).

        All CSR (ndof, ndof): the matrices of eq. 3.
        """
        return self.M, (self.C + speed * self.G).tocsr(), (self.K + speed * self.Krd).tocsr()

    def total_mass(self) -> float:
        """Sum of translational mass along x (kg)."""
        ux = np.array([n.endswith(':x') for n in self.dofs.names], dtype=float)
        return float(ux @ (self.M @ ux))


def build_model(config: 'RigConfig', extra_stations: Iterable[str] = ()) -> RotorModel:
    """Assemble ``config`` (RigConfig) into a :class:`RotorModel`."""
    return RotorModel(config, extra_stations)
