# SECRL / axial-flux (YASA) motor-generator hybrid-electric gearbox test rig,
# reconfigured with the shorter, lighter driveshaft that the report's
# predictions led to (section 3, fig. 22 discussion): a plain 0.8 m steel tube
# with light yokes instead of the 1.8 m multilayer telescopic shaft, the
# dynamometer moved 1 m closer. Everything else is config/secrl_yasa.yaml;
# all dimensions are ASSUMED (the report gives none).
rig: SECRL YASA hybrid-electric gearbox rig, short light driveshaft (assumed dimensions)
materials:
  steel: {E: 205 GPa, G: 79 GPa, density: 7850 kg/m^3, internal_damping: 2e-5 s}
  aluminium: {E: 70 GPa, G: 26 GPa, density: 2700 kg/m^3, internal_damping: 2e-5 s}
  nylon: {E: 3 GPa, G: 1.1 GPa, density: 1150 kg/m^3, internal_damping: 1e-4 s}
  rubber: {E: 4.8 MPa, G: 1.6 MPa, density: 1100 kg/m^3}
shafts:
  - {name: dyno, material: steel, start: 1.0 m,
     sections: [{length: 400 mm, outer_diameter: 60 mm, elements: 4}]}
  - {name: tele, material: steel,
     sections: [{length: 800 mm, outer_diameter: 60 mm, inner_diameter: 52 mm, elements: 8}]}
  - {name: gbx_out, material: steel,
     sections: [{length: 350 mm, outer_diameter: 50 mm, elements: 4}]}
  - {name: crank, material: steel, start: 2.2 m, speed_ratio: -1.0,
     sections: [{length: 350 mm, outer_diameter: 40 mm, elements: 4}]}
disks:
  - {name: dynamometer, at: dyno@200 mm, mass: 60 kg, polar_inertia: 0.6 kg*m^2,
     diametral_inertia: 0.5 kg*m^2}
  - {name: yoke1, at: tele@start, mass: 1.5 kg, polar_inertia: 4e-3 kg*m^2}
  - {name: yoke2, at: tele@end, mass: 1.5 kg, polar_inertia: 4e-3 kg*m^2}
  - {name: yasa_rotor, at: gbx_out@200 mm, mass: 14 kg, polar_inertia: 0.12 kg*m^2,
     diametral_inertia: 0.065 kg*m^2}
  - {name: flywheel, at: crank@300 mm, mass: 5 kg, polar_inertia: 0.03 kg*m^2,
     diametral_inertia: 0.016 kg*m^2}
bearings:
  - {name: dyno_b1, at: dyno@100 mm, k: {yy: 2e8 N/m, zz: 2e8 N/m, xx: 2e8 N/m},
     c: {yy: 2000 N*s/m, zz: 2000 N*s/m}}
  - {name: dyno_b2, at: dyno@300 mm, k: {yy: 2e8 N/m, zz: 2e8 N/m},
     c: {yy: 2000 N*s/m, zz: 2000 N*s/m}}
  - {name: gbx_b1, at: gbx_out@100 mm, to: engine_block, k: {yy: 1.5e8 N/m, zz: 1.5e8 N/m,
     xx: 1.5e8 N/m}}
  - {name: gbx_b2, at: gbx_out@300 mm, to: engine_block, k: {yy: 1.5e8 N/m, zz: 1.5e8 N/m}}
  - {name: main1, at: crank@50 mm, to: engine_block, k: {yy: 1e8 N/m, zz: 1e8 N/m, xx: 1e8 N/m}}
  - {name: main2, at: crank@250 mm, to: engine_block, k: {yy: 1e8 N/m, zz: 1e8 N/m}}
couplings:
  - {name: c1, between: [dyno@end, tele@start], model: ujoint, misalignment_angle: 1.5 deg}
  - {name: c2, between: [tele@end, gbx_out@start], model: ujoint, misalignment_angle: 1.5 deg,
     phase: 0 deg}
  - {name: c3, between: [gbx_out@end, crank@150 mm], model: gear_pair,
     geometry: {ratio: 1.0, mesh_stiffness: 3e8 N/m, base_radius: 40 mm}}
bodies:
  - name: engine_block
    mass: 55 kg
    center_of_gravity: [2.4 m, 0 m, 0.1 m]
    inertia: {xx: 1.2, yy: 1.6, zz: 1.5}
    mounts:
      - {name: m1, at: [2.2 m, 0.18 m, -0.1 m], model: sandwich_stud, material: rubber,
         geometry: {diameter: 60 mm, length: 30 mm, axis: z},
         damping: {x: 130 N*s/m, y: 130 N*s/m, z: 250 N*s/m}}
      - {name: m2, at: [2.2 m, -0.18 m, -0.1 m], model: sandwich_stud, material: rubber,
         geometry: {diameter: 60 mm, length: 30 mm, axis: z},
         damping: {x: 130 N*s/m, y: 130 N*s/m, z: 250 N*s/m}}
      - {name: m3, at: [2.6 m, 0.18 m, -0.1 m], model: sandwich_stud, material: rubber,
         geometry: {diameter: 60 mm, length: 30 mm, axis: z},
         damping: {x: 130 N*s/m, y: 130 N*s/m, z: 250 N*s/m}}
      - {name: m4, at: [2.6 m, -0.18 m, -0.1 m], model: sandwich_stud, material: rubber,
         geometry: {diameter: 60 mm, length: 30 mm, axis: z},
         damping: {x: 130 N*s/m, y: 130 N*s/m, z: 250 N*s/m}}
engine: {cylinders: 2, strokes: 4}
operating_range: {min: 2000 rpm, max: 5500 rpm}
# Lateral excitation of the driveshaft: 1X unbalance and 2X from the U-joints;
# the firing orders act mainly on torsion (add them to study torsional criticals).
orders: [1, 2]
sensors:
  - {name: tele_mid_y, at: tele@400 mm, direction: y}
  - {name: tele_mid_z, at: tele@400 mm, direction: z}
  - {name: block_y, at: engine_block, direction: y}
  - {name: block_z, at: engine_block, direction: z}
