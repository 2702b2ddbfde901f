"""
Mode shapes along the driveline (report fig. 21): lateral in both planes, torsion, block motion.

:func:`shape_lines` turns one complex mode shape into real curves along the
rig x axis; :func:`plot_mode_shapes` draws a column of physical modes (a
lateral pair's two members in one row, y plane of one and z plane of the
other), each labelled with its frequency in Hz and in rpm (cycles per
minute), family and whirl.
"""
from dataclasses import replace
import os
from typing import Any, TYPE_CHECKING, Union

import numpy as np
from rotor_model.config import DIRECTIONS
from rotor_model.plots import FAMILY_COLOURS, plt, save_figure, wrapped
from rotor_model.results import Mode

if TYPE_CHECKING:
    from rotor_model.assembly import RotorModel

_Y, _RZ, _Z, _RY, _X, _RX = range(6)
# Torsion is drawn as the rim displacement at this radius (m), comparable with translations.
TORSION_RADIUS = 0.1


def _phase(*parts):
    """Return the unit phasor that makes the largest entry of ``parts`` real positive."""
    values = np.concatenate([np.ravel(p) for p in parts]).astype(complex)
    if not np.any(values):
        return 1.0
    peak = values[int(np.argmax(np.abs(values)))]
    return np.conj(peak) / abs(peak)


def shape_lines(model: 'RotorModel', mode: Mode) -> dict[str, dict[str, dict[str, Any]]]:
    """
    Real mode-shape curves of one Mode along the rig x axis.

    Returns ``{'shafts': {name: {'x', 'v', 'w', 'phi'}}, 'bodies': {name:
    {'x', 'v', 'w', 'phi', 'centre'}}}`` with ``x`` in m. ``v``/``w`` are the
    lateral y/z translations (each plane phase-aligned on its largest entry,
    shafts and block together), ``phi`` the torsion shown as the rim
    displacement at :data:`TORSION_RADIUS`; all share one scale, the largest
    of them = 1, so a flat panel means the mode has little of that motion.
    Bodies give the rigid block's lateral line over the x span of its mounts
    (v = y + θz·Δx, w = z − θy·Δx) and its roll at the CG.
    """
    shape = np.asarray(mode.shape)
    nodes = np.arange(model.n_shaft_nodes)
    v = shape[6 * nodes + _Y]
    w = shape[6 * nodes + _Z]
    phi = TORSION_RADIUS * shape[6 * nodes + _RX]
    bodies = {}
    for body in model.config.bodies:
        base = model.dofs.index(f'{body.name}:{DIRECTIONS[0]}')
        q = shape[base:base + 6]
        centre = body.center_of_gravity[0]
        xs = [m.at[0] for m in body.mounts] + [centre]
        x = np.linspace(min(xs), max(xs), 5)
        bodies[body.name] = {'x': x, 'v': q[_Y] + q[_RZ] * (x - centre),
                             'w': q[_Z] - q[_RY] * (x - centre),
                             'phi': TORSION_RADIUS * np.array([q[_RX]]), 'centre': centre}
    turn = {key: _phase(base, *[b[key] for b in bodies.values()])
            for key, base in (('v', v), ('w', w), ('phi', phi))}
    v, w, phi = (np.real(a * turn[k]) for a, k in ((v, 'v'), (w, 'w'), (phi, 'phi')))
    for b in bodies.values():
        for key in ('v', 'w', 'phi'):
            b[key] = np.real(b[key] * turn[key])
    parts = [v, w, phi] + [np.r_[b['v'], b['w'], b['phi']] for b in bodies.values()]
    scale = max(float(np.max(np.abs(p))) for p in parts if np.size(p)) or 1.0
    names = np.array(model.node_shaft[:model.n_shaft_nodes])
    shafts = {name: {'x': model.node_x[names == name], 'v': v[names == name] / scale,
                     'w': w[names == name] / scale, 'phi': phi[names == name] / scale}
              for name in dict.fromkeys(names)}
    for b in bodies.values():
        b['v'], b['w'], b['phi'] = b['v'] / scale, b['w'] / scale, b['phi'] / scale
    return {'shafts': shafts, 'bodies': bodies}


def mode_label(mode: Union[Mode, list[Mode], tuple[Mode, ...]]) -> str:
    """'131.7 Hz = 7901 rpm, lateral, forward' for a Mode, '58.0 / 58.7 Hz = ...' for a pair."""
    group = mode if isinstance(mode, (list, tuple)) else [mode]
    hz = ' / '.join(f'{m.frequency_hz:.1f}' for m in group)
    rpm = ' / '.join(f'{m.frequency_hz * 60.0:.0f}' for m in group)
    label = f'{hz} Hz = {rpm} rpm, {group[0].family}'
    whirls = [m.whirl for m in group if m.whirl != 'none']
    return label + (f', {" / ".join(whirls)} whirl' if whirls else '')


def drawn_mode(group: list | tuple) -> Mode:
    """
    Return the Mode one row of the plot draws for a physical mode ``group`` (1-2 Modes).

    A pair of planar members (y of one, z of the other) is drawn as their sum,
    each member scaled to unit peak, so both planes show; a circular-whirl
    pair moves in both planes already and is drawn as its first member.
    """
    if len(group) == 1 or min(_plane_share(m) for m in group) > 0.25:
        return group[0]
    shape = sum(np.asarray(m.shape) / np.max(np.abs(m.shape)) for m in group)
    return replace(group[0], shape=shape)


def _plane_share(mode):
    """Fraction of the lateral size in the weaker plane (0 planar, 0.5 circular)."""
    shape = np.asarray(mode.shape)
    v, w = np.sum(np.abs(shape[_Y::6]) ** 2), np.sum(np.abs(shape[_Z::6]) ** 2)
    return min(v, w) / (v + w) if v + w > 0 else 0.0


def plot_mode_shapes(model: 'RotorModel', found: list, path: Union[str, os.PathLike],
                     title: str = '', speed_rpm: float = 0.0) -> None:
    """
    Write the mode shapes of ``found`` to ``path`` (PNG).

    ``found`` lists Modes or physical-mode groups (lists of Modes, see
    :func:`rotor_model.modal.physical_modes`). One row per entry: lateral y
    (solid) and z (dashed) along the driveline with the engine block's rigid
    line in bold, and torsion on the right.
    """
    groups = [g if isinstance(g, (list, tuple)) else [g] for g in found]
    rows = max(1, len(groups))
    fig, axes = plt.subplots(rows, 2, figsize=(12, 2.2 * rows + 0.8), dpi=100, squeeze=False,
                             gridspec_kw={'width_ratios': [3, 1]})
    for ax_lat, ax_tor, group in zip(axes[:, 0], axes[:, 1], groups):
        mode = drawn_mode(group)
        lines = shape_lines(model, mode)
        colour = FAMILY_COLOURS.get(mode.family, 'black')
        for name, s in lines['shafts'].items():
            ax_lat.plot(s['x'], s['v'], '-', color=colour, lw=1.4)
            ax_lat.plot(s['x'], s['w'], '--', color=colour, lw=1.4)
            ax_tor.plot(s['x'], s['phi'], '-', color='tab:red', lw=1.2)
        for name, b in lines['bodies'].items():
            ax_lat.plot(b['x'], b['v'], '-', color='tab:purple', lw=4, alpha=0.6)
            ax_lat.plot(b['x'], b['w'], '--', color='tab:purple', lw=4, alpha=0.6)
            ax_tor.plot([b['centre']], b['phi'], 's', color='tab:purple')
        ax_lat.axhline(0.0, color='grey', lw=0.6)
        ax_tor.axhline(0.0, color='grey', lw=0.6)
        ax_lat.set_ylim(-1.15, 1.15)
        ax_tor.set_ylim(-1.15, 1.15)
        ax_lat.set_ylabel('mode ' + '+'.join(str(m.index) for m in group))
        ax_lat.set_title(mode_label(group), fontsize=9, loc='left')
        ax_tor.set_title(f'torsion (rim at {TORSION_RADIUS * 1e3:.0f} mm)', fontsize=9, loc='left')
        ax_lat.grid(alpha=0.3)
        ax_tor.grid(alpha=0.3)
    axes[-1, 0].set_xlabel('axial position x (m)   — y plane, -- z plane, bold: engine block')
    axes[-1, 1].set_xlabel('axial position x (m)')
    heading = f'Mode shapes at {speed_rpm:g} rpm'
    fig.suptitle(wrapped(f'{heading} — {title}' if title else heading))
    fig.tight_layout()
    save_figure(fig, path)


def dominant_part(model: 'RotorModel', mode: Mode) -> tuple[str, float]:
    """Name of the shaft or body carrying the most kinetic energy in ``mode``, and its share."""
    shape = np.asarray(mode.shape)
    kinetic = np.real(np.conj(shape) * (model.M @ shape))
    parts: dict[str, float] = {}
    for i, name in enumerate(model.dofs.names):
        owner = name.split('@')[0] if '@' in name else name.split(':')[0]
        parts[owner] = parts.get(owner, 0.0) + kinetic[i]
    total = sum(parts.values()) or 1.0
    owner = max(parts, key=parts.__getitem__)
    return owner, parts[owner] / total
