# Small engine/pillow-block rig for the FRF correlation tests (test_correlation.py).
# Illustrative dimensions. hammer_measured.uff / hammer_measured_pb_y.csv hold the
# "measured" impact-hammer FRFs of a perturbed copy of this rig (see make_hammer_data.py).
rig: hammer test rig
materials:
  steel: {E: 205 GPa, G: 79 GPa, density: 7850 kg/m^3}
shafts:
  - name: pb
    material: steel
    start: 0 m
    sections:
      - {length: 600 mm, outer_diameter: 35 mm, elements: 6}
  - name: crank
    material: steel
    sections:
      - {length: 150 mm, outer_diameter: 40 mm, elements: 3}
disks:
  - {name: hub, at: pb@300 mm, mass: 6 kg, polar_inertia: 0.02 kg*m^2, diametral_inertia: 0.012 kg*m^2}
  - {name: flywheel, at: crank@end, mass: 8 kg, polar_inertia: 0.06 kg*m^2, diametral_inertia: 0.03 kg*m^2}
bearings:
  - {name: b1, at: pb@50 mm, k: {yy: 2e7 N/m, zz: 2e7 N/m, xx: 1e8 N/m}, c: {yy: 3000 N*s/m, zz: 3000 N*s/m}}
  - {name: b2, at: pb@550 mm, k: {yy: 2e7 N/m, zz: 2e7 N/m}, c: {yy: 3000 N*s/m, zz: 3000 N*s/m}}
  - {name: main1, at: crank@20 mm, to: engine_block, k: {yy: 1e8 N/m, zz: 1e8 N/m, xx: 5e7 N/m}}
  - {name: main2, at: crank@100 mm, to: engine_block, k: {yy: 1e8 N/m, zz: 1e8 N/m}}
couplings:
  - {name: c1, between: [pb@end, crank@start], stiffness: {torsional: 1.5e3 N*m/rad, radial: 5e6 N/m, angular: 1e3 N*m/rad, axial: 5e6 N/m}, damping: {torsional: 1 N*m*s/rad, radial: 100 N*s/m}}
bodies:
  - name: engine_block
    mass: 30 kg
    center_of_gravity: [0.72 m, 0 m, 0.10 m]
    inertia: {xx: 0.5, yy: 0.8, zz: 0.7}
    mounts:
      - {at: [0.60 m, 0.12 m, 0 m], stiffness: {x: 2e5 N/m, y: 2e5 N/m, z: 4e5 N/m}, damping: {x: 150 N*s/m, y: 150 N*s/m, z: 200 N*s/m}}
      - {at: [0.60 m, -0.12 m, 0 m], stiffness: {x: 2e5 N/m, y: 2e5 N/m, z: 4e5 N/m}, damping: {x: 150 N*s/m, y: 150 N*s/m, z: 200 N*s/m}}
      - {at: [0.84 m, 0.12 m, 0 m], stiffness: {x: 2e5 N/m, y: 2e5 N/m, z: 4e5 N/m}, damping: {x: 150 N*s/m, y: 150 N*s/m, z: 200 N*s/m}}
      - {at: [0.84 m, -0.12 m, 0 m], stiffness: {x: 2e5 N/m, y: 2e5 N/m, z: 4e5 N/m}, damping: {x: 150 N*s/m, y: 150 N*s/m, z: 200 N*s/m}}
engine: {cylinders: 1, strokes: 4}
operating_range: {min: 1500 rpm, max: 6000 rpm}
sensors:
  - {name: pb_y, at: pb@50 mm, direction: y}
  - {name: hub_y, at: pb@300 mm, direction: y}
  - {name: block_y, at: engine_block, direction: y}
