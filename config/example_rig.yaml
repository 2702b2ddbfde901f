# Built-in example: a small SmEARF-like single-cylinder engine dynamometer rig.
# Dimensions are illustrative (not measured); see smearf_4hp.yaml for the
# calibrated model of the report's rig. Quantities: SI numbers or unit strings.
rig: example 4 hp engine dynamometer rig
materials:
  steel: {E: 205 GPa, G: 79 GPa, density: 7850 kg/m^3, internal_damping: 2e-5 s}
shafts:
  - name: xhd               # dynamometer shaft
    material: steel
    start: 0 m
    sections:
      - {length: 300 mm, outer_diameter: 50 mm, elements: 6}
  - name: shft2             # intermediate driveshaft
    material: steel
    sections:
      - {length: 500 mm, outer_diameter: 32 mm, inner_diameter: 22 mm, elements: 8}
  - name: tqt               # torque-sensor shaft
    material: steel
    sections:
      - {length: 200 mm, outer_diameter: 40 mm, elements: 4}
  - name: pb                # pillow-block shaft
    material: steel
    sections:
      - {length: 400 mm, outer_diameter: 35 mm, elements: 6}
  - name: crank             # engine crankshaft stub with flywheel
    material: steel
    beam: timoshenko
    sections:
      - {length: 150 mm, outer_diameter: 40 mm, elements: 3}
disks:
  - {name: dyno, at: xhd@150 mm, mass: 40 kg, polar_inertia: 0.9 kg*m^2, diametral_inertia: 0.5 kg*m^2}
  - {name: JTQT, at: tqt@100 mm, mass: 2 kg, polar_inertia: 0.002 kg*m^2}
  - {name: flywheel, at: crank@end, mass: 8 kg, polar_inertia: 0.06 kg*m^2, diametral_inertia: 0.03 kg*m^2}
bearings:
  - {name: b1, at: xhd@20 mm, k: {yy: 2e8 N/m, zz: 2e8 N/m}, c: {yy: 500 N*s/m, zz: 500 N*s/m}}
  - {name: b2, at: xhd@280 mm, k: {yy: 2e8 N/m, zz: 2e8 N/m, xx: 1e8 N/m}, c: {yy: 500 N*s/m, zz: 500 N*s/m}}
  - {name: b3, at: tqt@20 mm, k: {yy: 1e8 N/m, zz: 1e8 N/m}, c: {yy: 300 N*s/m, zz: 300 N*s/m}}
  - {name: b4, at: tqt@180 mm, k: {yy: 1e8 N/m, zz: 1e8 N/m}, c: {yy: 300 N*s/m, zz: 300 N*s/m}}
  - {name: b5, at: pb@30 mm, k: {yy: 5e7 N/m, zz: 5e7 N/m}, c: {yy: 300 N*s/m, zz: 300 N*s/m}}
  - {name: b6, at: pb@370 mm, k: {yy: 5e7 N/m, zz: 5e7 N/m}, c: {yy: 300 N*s/m, zz: 300 N*s/m}}
  - {name: main1, at: crank@20 mm, to: engine_block, k: {yy: 1e8 N/m, zz: 1e8 N/m, xx: 5e7 N/m}}
  - {name: main2, at: crank@100 mm, to: engine_block, k: {yy: 1e8 N/m, zz: 1e8 N/m}}
couplings:
  - {name: c1, between: [xhd@end, shft2@start], stiffness: {torsional: 8e3 N*m/rad, radial: 1e7 N/m, angular: 2e3 N*m/rad, axial: 1e7 N/m}, damping: {torsional: 2 N*m*s/rad}}
  - {name: c2, between: [shft2@end, tqt@start], stiffness: {torsional: 8e3 N*m/rad, radial: 1e7 N/m, angular: 2e3 N*m/rad, axial: 1e7 N/m}, damping: {torsional: 2 N*m*s/rad}}
  - {name: c3, between: [tqt@end, pb@start], stiffness: {torsional: 2e4 N*m/rad, radial: 2e7 N/m, angular: 5e3 N*m/rad, axial: 2e7 N/m}}
  - {name: c4, between: [pb@end, crank@start], stiffness: {torsional: 1.5e3 N*m/rad, radial: 5e6 N/m, angular: 1e3 N*m/rad, axial: 5e6 N/m}, damping: {torsional: 1 N*m*s/rad, radial: 100 N*s/m}}
bodies:
  - name: engine_block
    mass: 30 kg
    center_of_gravity: [1.62 m, 0 m, 0.10 m]   # rig frame: x along the driveline, z up
    inertia: {xx: 0.5, yy: 0.8, zz: 0.7}         # kg*m^2 about the CG
    mounts:
      - {at: [1.50 m, 0.12 m, 0 m], stiffness: {x: 2e5 N/m, y: 2e5 N/m, z: 4e5 N/m}, damping: {x: 150 N*s/m, y: 150 N*s/m, z: 200 N*s/m}}
      - {at: [1.50 m, -0.12 m, 0 m], stiffness: {x: 2e5 N/m, y: 2e5 N/m, z: 4e5 N/m}, damping: {x: 150 N*s/m, y: 150 N*s/m, z: 200 N*s/m}}
      - {at: [1.74 m, 0.12 m, 0 m], stiffness: {x: 2e5 N/m, y: 2e5 N/m, z: 4e5 N/m}, damping: {x: 150 N*s/m, y: 150 N*s/m, z: 200 N*s/m}}
      - {at: [1.74 m, -0.12 m, 0 m], stiffness: {x: 2e5 N/m, y: 2e5 N/m, z: 4e5 N/m}, damping: {x: 150 N*s/m, y: 150 N*s/m, z: 200 N*s/m}}
engine: {cylinders: 1, strokes: 4}
operating_range: {min: 1500 rpm, max: 6000 rpm}
sensors:
  # An XY proximity-probe pair on the pillow-block shaft's coupling end (pb@end, 30 mm
  # outboard of b6, next to the flexible coupling c4 to the engine crank), where the shaft
  # moves. At pb@30 mm they read the journal inside b5 (5e7 N/m), which pins the shaft:
  # the FRF and unbalance experiments there found no resonance peak at all.
  - {name: pb_y, at: pb@end, direction: y, unbalance: [{at: pb@200 mm, me: 2e-4 kg*m}]}
  - {name: pb_z, at: pb@end, direction: z}
  - {name: block_y, at: engine_block, direction: y}
  - {name: block_z, at: engine_block, direction: z}
