"""
Friswell's example 5.9.1 rotor, built both in ROSS and as a rotor_model rig config.

Friswell, Penny, Garvey and Lees, *Dynamics of Rotating Machines* (2010),
example 5.9.1: a 1.5 m long, 50 mm diameter steel shaft (E = 211 GPa,
G = 81.2 GPa, density 7810 kg/m^3) carrying two steel disks, 70 mm wide, of
280 mm diameter at 0.5 m and 350 mm diameter at 1.0 m, on isotropic 1 MN/m
bearings (no damping) at both ends. ROSS ships the same rotor, with
anisotropic bearings, as its ``rotor3`` test fixture; its disks have a 50 mm
bore (the shaft carries the mass under the disk), and so do ours.

Both models use the same beam options: ``'timoshenko'`` is ROSS
``shear_effects=True`` (Cowper's coefficient) and ``'euler-bernoulli'`` is
ROSS ``shear_effects=False``; rotary inertia and gyroscopics are on in both.
Node 0 is the left bearing; the disks sit on nodes, at any element count
(elements are spread over the three 0.5 m bays, left bays first).

Other bench scripts import this module (``import ross_rotor`` from bench/);
tests load it by path. Run it as a script to print both codes' natural
frequencies at 0 and 4000 rpm, with ``--yaml`` to print our rig config as
YAML, or with ``--write-reference FILE`` to store the ROSS values the
cross-check test compares against.
"""
import argparse
import json
import math
import sys

import numpy as np
import yaml

E = 211e9
G = 81.2e9
DENSITY = 7810.0
SHAFT_LENGTH = 1.5
SHAFT_DIAMETER = 0.05
BAY_LENGTHS = (0.5, 0.5, 0.5)
DISK_WIDTH = 0.07
DISK_BORE = 0.05
DISK_DIAMETERS = (0.28, 0.35)
BEARING_STIFFNESS = 1e6
BEAMS = ('timoshenko', 'euler-bernoulli')
REFERENCE_SPEEDS_RPM = (0.0, 4000.0)
REFERENCE_ELEMENTS = (6, 24)
REFERENCE_COUNT = 12
RIGID_RAD_S = 0.1


def bay_elements(elements):
    """
    Split ``elements`` shaft elements over the three bays.

    Returns a tuple of three ints summing to ``elements`` (>= 3), the extra
    elements going to the left bays.
    """
    if elements < 3:
        raise ValueError(f'elements = {elements}: the rotor needs at least 3 elements '
                         f'(one per bay between bearing, disk, disk, bearing)')
    base, extra = divmod(elements, 3)
    return tuple(base + (1 if i < extra else 0) for i in range(3))


def disk_properties(outer_diameter):
    """
    Mass (kg), polar and diametral inertia (kg*m^2) of one disk.

    Hollow cylinder of Friswell's appendix 1 (as ROSS DiskElement.from_geometry):
    m = rho*pi*w*(do^2 - di^2)/4, Ip = m*(do^2 + di^2)/8, Id = Ip/2 + m*w^2/12.
    """
    mass = DENSITY * math.pi * DISK_WIDTH * (outer_diameter ** 2 - DISK_BORE ** 2) / 4
    polar = mass * (outer_diameter ** 2 + DISK_BORE ** 2) / 8
    diametral = polar / 2 + mass * DISK_WIDTH ** 2 / 12
    return mass, polar, diametral


def rig_config(elements=6, beam='timoshenko'):
    """
    Return the rotor as a rotor_model rig config dict (SI numbers).

    ``elements`` is the total number of shaft elements (>= 3); ``beam`` is
    ``'timoshenko'`` or ``'euler-bernoulli'``. Pass it to
    ``rotor_model.config.load_config``.
    """
    if beam not in BEAMS:
        raise ValueError(f'beam = {beam!r}; allowed: {BEAMS}')
    disks = []
    position = 0.0
    for number, (bay, diameter) in enumerate(zip(BAY_LENGTHS, DISK_DIAMETERS), start=1):
        position += bay
        mass, polar, diametral = disk_properties(diameter)
        disks.append({'name': f'disk{number}', 'at': f'shaft@{position} m', 'mass': mass,
                      'polar_inertia': polar, 'diametral_inertia': diametral})
    stiffness = {'yy': BEARING_STIFFNESS, 'zz': BEARING_STIFFNESS}
    return {
        'rig': f'Friswell example 5.9.1 ({elements} elements, {beam})',
        'materials': {'steel': {'E': E, 'G': G, 'density': DENSITY}},
        'shafts': [{
            'name': 'shaft', 'material': 'steel', 'beam': beam, 'start': 0.0,
            'sections': [{'length': length, 'outer_diameter': SHAFT_DIAMETER,
                          'inner_diameter': 0.0, 'elements': count}
                         for length, count in zip(BAY_LENGTHS, bay_elements(elements))],
        }],
        'disks': disks,
        'bearings': [{'name': 'left', 'at': 'shaft@start', 'k': dict(stiffness)},
                     {'name': 'right', 'at': 'shaft@end', 'k': dict(stiffness)}],
    }


def ross_rotor(elements=6, beam='timoshenko'):
    """
    Return the same rotor as a ``ross.Rotor`` (imports ross, a bench extra).

    Node numbering: 0 = left bearing, ``elements`` = right bearing.
    """
    import ross as rs
    counts = bay_elements(elements)
    steel = rs.Material(name='Friswell_steel', rho=DENSITY, E=E, G_s=G)
    shaft = [rs.ShaftElement(length / count, 0.0, SHAFT_DIAMETER, material=steel,
                             shear_effects=(beam == 'timoshenko'), rotary_inertia=True,
                             gyroscopic=True, shear_method_calc='cowper')
             for length, count in zip(BAY_LENGTHS, counts) for _ in range(count)]
    disks = [rs.DiskElement.from_geometry(n=node, material=steel, width=DISK_WIDTH,
                                          i_d=DISK_BORE, o_d=diameter)
             for node, diameter in zip(np.cumsum(counts)[:2], DISK_DIAMETERS)]
    bearings = [rs.BearingElement(n=node, kxx=BEARING_STIFFNESS, kyy=BEARING_STIFFNESS,
                                  cxx=0.0, cyy=0.0) for node in (0, elements)]
    return rs.Rotor(shaft, disks, bearings)


def ross_whirl(direction):
    """Map a ROSS whirl label ('Forward', 'Backward', 'Mixed', None) to ours."""
    return {'Forward': 'forward', 'Backward': 'backward'}.get(str(direction), 'none')


def ross_modes(rotor, speed_rad_s, count=REFERENCE_COUNT):
    """
    Lowest ``count`` non-rigid modes of a ``ross.Rotor`` at one speed.

    Dense ``scipy.linalg.eig`` of ROSS's state matrix (``sparse=False``), its
    rigid-body (|lambda| < 0.1 rad/s) roots dropped by ROSS. Returns
    (frequency_hz (count,), whirl list[str]) sorted by damped frequency.
    """
    modal = rotor.run_modal(speed=speed_rad_s, num_modes=2 * count, sparse=False)
    frequency_hz = np.asarray(modal.wd[:count]) / (2 * math.pi)
    whirl = [ross_whirl(direction) for direction in modal.whirl_direction()[:count]]
    return frequency_hz, whirl


def our_modes(config, speed_rad_s, count=REFERENCE_COUNT):
    """
    Lowest ``count`` non-rigid modes of a rig config dict with rotor_model.

    Returns (frequency_hz (count,), whirl list[str], family list[str]).
    """
    from rotor_model.assembly import build_model
    from rotor_model.config import load_config
    from rotor_model.modal import modes
    model = build_model(load_config(config))
    found = [m for m in modes(model, speed=speed_rad_s, count=count + 8) if not m.is_rigid]
    found = sorted(found, key=lambda m: m.frequency_hz)[:count]
    return (np.array([m.frequency_hz for m in found]), [m.whirl for m in found],
            [m.family for m in found])


def reference(elements_list=REFERENCE_ELEMENTS, speeds_rpm=REFERENCE_SPEEDS_RPM):
    """
    ROSS natural frequencies of the rotor for every beam, mesh and speed.

    Returns the JSON document of test/data/ross_friswell_591.json: ROSS
    version, the generating command and one case per (beam, elements, speed)
    with our rig config and ROSS's lowest non-rigid frequencies (Hz) and whirl.
    """
    import ross as rs
    cases = []
    for beam in BEAMS:
        for elements in elements_list:
            rotor = ross_rotor(elements, beam)
            for rpm in speeds_rpm:
                frequency_hz, whirl = ross_modes(rotor, rpm * math.pi / 30)
                cases.append({'beam': beam, 'elements': elements, 'speed_rpm': rpm,
                              'frequency_hz': [float(f) for f in frequency_hz],
                              'whirl': whirl, 'config': rig_config(elements, beam)})
    return {
        'description': 'Friswell et al. (2010) example 5.9.1 rotor, natural frequencies '
                       'computed by ROSS (dense eig, rigid-body roots dropped)',
        'ross_version': rs.__version__,
        'generator': 'python bench/ross_rotor.py --write-reference '
                     'test/data/ross_friswell_591.json',
        'cases': cases,
    }


def main(argv=None):
    """Print ROSS and rotor_model frequencies side by side, or write the reference file."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--write-reference', metavar='FILE',
                        help='store the ROSS reference frequencies as JSON in FILE')
    parser.add_argument('--elements', type=int, default=6)
    parser.add_argument('--beam', choices=BEAMS, default='timoshenko')
    parser.add_argument('--yaml', action='store_true', help='print our rig config as YAML')
    args = parser.parse_args(argv)
    if args.yaml:
        print(yaml.safe_dump(rig_config(args.elements, args.beam), sort_keys=False), end='')
        return 0
    if args.write_reference:
        document = reference()
        with open(args.write_reference, 'w') as stream:
            json.dump(document, stream, indent=1)
            stream.write('\n')
        print(f'wrote {len(document["cases"])} ROSS cases to {args.write_reference}')
        return 0
    rotor = ross_rotor(args.elements, args.beam)
    config = rig_config(args.elements, args.beam)
    for rpm in REFERENCE_SPEEDS_RPM:
        theirs, their_whirl = ross_modes(rotor, rpm * math.pi / 30)
        ours, our_whirl, family = our_modes(config, rpm * math.pi / 30)
        print(f'\n{args.elements} elements, {args.beam}, {rpm:.0f} rpm')
        print(f'{"ROSS Hz":>10} {"ours Hz":>10} {"diff %":>8}  whirl (ROSS/ours)  family')
        for row in zip(theirs, ours, their_whirl, our_whirl, family):
            print(f'{row[0]:10.4f} {row[1]:10.4f} {100 * (row[1] / row[0] - 1):8.4f}  '
                  f'{row[2]:>8}/{row[3]:<8}  {row[4]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
