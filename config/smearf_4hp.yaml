# SmEARF with the single-cylinder 4 hp engine (report figs. 13-18, section 3).
#
# The report gives no dimensions. Every length, diameter, mass, inertia and
# support stiffness below is ASSUMED (plausible for a 4 hp / 3 kW test cell)
# and was CALIBRATED so that the model at 0 rpm reproduces what the report
# measured with the impact hammer: a first mode near 50 Hz dominated by engine
# block pitch, and modes near 130 Hz and 240 Hz that are shaft modes with
# little engine-block motion. Shafts follow fig. 14 from the dynamometer end:
# XHD, GBX, shft2, TQT, shft3, spindle, shft4, PB, then the engine coupling
# (c8 - hub - c9, a double-flex disc coupling) and the engine crank stub with
# its flywheel, carried by the block's main bearings.
#
# Fig. 18: "the 1st and 2nd lateral modes split into forward and backward whirl
# pairs due the engine/flywheel gyroscopic effects which become pronounced due
# to the relatively soft engine mounts allowing whirl to occur". The values
# marked "fig. 18" make that happen: the disc coupling lets the crank and
# flywheel tilt with the block, and the block's CG height and yaw inertia bring
# its pitch (49.3 Hz) and yaw (56.6 Hz) modes together, so I_p*Omega couples them
# into a backward (falling) and a forward (rising) branch: 47.9 / 57.8 Hz at
# 5000 rpm (docs/design-studies.md, figure 18). With stiff flanges at c8/c9 the
# flywheel tilted only 0.35 rad per rad of block pitch and both stayed flat.
rig: SmEARF 4 hp single-cylinder engine (assumed dimensions, calibrated to report sec. 3)
materials:
  steel: {E: 205 GPa, G: 79 GPa, density: 7850 kg/m^3, internal_damping: 2e-5 s}
  rubber: {E: 4.8 MPa, G: 1.6 MPa, density: 1100 kg/m^3}
  giubo: {E: 80 MPa, G: 27 MPa, density: 1300 kg/m^3}   # fabric-reinforced flex-disk rubber
shafts:
  - {name: xhd, material: steel, start: 0 mm,
     sections: [{length: 300 mm, outer_diameter: 40 mm, elements: 4}]}
  - {name: gbx, material: steel,
     sections: [{length: 200 mm, outer_diameter: 35 mm, elements: 2}]}
  - {name: shft2, material: steel,
     sections: [{length: 250 mm, outer_diameter: 40 mm, elements: 3}]}
  - {name: tqt, material: steel,
     sections: [{length: 150 mm, outer_diameter: 30 mm, elements: 2}]}
  - {name: shft3, material: steel,
     sections: [{length: 300 mm, outer_diameter: 40 mm, elements: 3}]}
  - {name: spindle, material: steel,
     sections: [{length: 200 mm, outer_diameter: 40 mm, elements: 2}]}
  - {name: shft4, material: steel,
     sections: [{length: 500 mm, outer_diameter: 50 mm, inner_diameter: 40 mm, elements: 4}]}
  - {name: pb, material: steel,
     sections: [{length: 150 mm, outer_diameter: 35 mm, elements: 2}]}
  - {name: hub, material: steel,
     sections: [{length: 60 mm, outer_diameter: 60 mm, inner_diameter: 30 mm, elements: 1}]}
  - {name: crank, material: steel,
     sections: [{length: 180 mm, outer_diameter: 30 mm, elements: 3}]}
disks:
  - {name: dyno, at: xhd@150 mm, mass: 25 kg, polar_inertia: 0.12 kg*m^2,
     diametral_inertia: 0.15 kg*m^2}
  - {name: JTQT, at: tqt@75 mm, mass: 1.5 kg, polar_inertia: 0.002 kg*m^2}
  - {name: shft4_flange_a, at: shft4@start, mass: 1.2 kg, polar_inertia: 2e-3 kg*m^2}
  - {name: shft4_slip_yoke, at: shft4@250 mm, mass: 0.6 kg, polar_inertia: 5e-4 kg*m^2}
  - {name: shft4_flange_b, at: shft4@end, mass: 1.2 kg, polar_inertia: 2e-3 kg*m^2}
  # Flywheel (ASSUMED, not in the report): a 4 hp single-cylinder petrol engine of the
  # GX160 class (Honda GX160: 4.8 hp, 3600 rpm) has a cast flywheel with magneto magnets
  # and fan of about 3.5 kg on some 230 mm; with the starter cup and the dynamometer
  # adaptor plate, 5 kg on 240 mm, rim-heavy: I_p = 0.63 m r^2 =
  # 0.63 * 5 kg * (0.12 m)^2 = 0.045 kg*m^2 (a uniform disk: 0.5 m r^2 = 0.036), and
  # 35 mm thick: I_d = I_p/2 + m t^2/12 = 0.023 -> 0.025 kg*m^2 with the adaptor plate.
  # Heavier flywheels (a 170F diesel's 0.07 kg*m^2) drop the first torsional mode below the
  # 50 Hz block pitch mode, against the hammer test. fig. 18 position: on a horizontal-shaft engine
  # the flywheel, fan and recoil starter sit on the crank's far end, outboard of main2,
  # and the dynamometer takes the PTO end (c9), so crank@170 mm (was crank@20 mm, between
  # the coupling and main1: overhung there, its own tilt pair at 229 Hz lay 7 Hz from the
  # 236 Hz shaft pair and the two crossed under the hammer-test calibration's mount/c6
  # changes). The adaptor plate is lumped in: its I_p acts on the block wherever it spins
  # along the crank. Carried by the block and free to tilt with it (disc coupling
  # c8-hub-c9), its I_p*Omega splits the block's pitch and yaw modes into backward/forward
  # whirl (report fig. 18, docs/design-studies.md).
  - {name: flywheel, at: crank@170 mm, mass: 5 kg, polar_inertia: 0.045 kg*m^2,
     diametral_inertia: 0.025 kg*m^2}
bearings:
  - {name: b1, at: xhd@50 mm, k: {yy: 2e8 N/m, zz: 2e8 N/m, xx: 4e8 N/m}}
  - {name: b2, at: xhd@250 mm, k: {yy: 2e8 N/m, zz: 2e8 N/m}}
  - {name: b3, at: gbx@30 mm, k: {yy: 1e8 N/m, zz: 1e8 N/m}}
  - {name: b4, at: gbx@170 mm, k: {yy: 1e8 N/m, zz: 1e8 N/m}}
  - {name: b5, at: tqt@20 mm, k: {yy: 5e7 N/m, zz: 5e7 N/m}}
  - {name: b6, at: tqt@130 mm, k: {yy: 5e7 N/m, zz: 5e7 N/m}}
  - {name: b7, at: spindle@30 mm, k: {yy: 1e8 N/m, zz: 1e8 N/m}}
  - {name: b8, at: spindle@170 mm, k: {yy: 1e8 N/m, zz: 1e8 N/m}}
  - {name: b9, at: pb@30 mm, k: {yy: 1e7 N/m, zz: 1e7 N/m}}
  - {name: b10, at: pb@120 mm, k: {yy: 1e7 N/m, zz: 1e7 N/m}}
  - {name: main1, at: crank@80 mm, to: engine_block, k: {yy: 1e8 N/m, zz: 1e8 N/m, xx: 4e8 N/m}}
  - {name: main2, at: crank@160 mm, to: engine_block, k: {yy: 1e8 N/m, zz: 1e8 N/m}}
couplings:
  # c1-c4: flange / disk couplings, stiffness from the unit-load FEA table (fig. 6)
  - {name: c1, between: [xhd@end, gbx@start], model: flange,
     geometry: {y: 5e8 N/m, z: 5e8 N/m, x: 5e8 N/m, rz: 1e5 N*m/rad, ry: 1e5 N*m/rad, rx: {load: 1000 N*m, deflection: 4 mrad}}}
  - {name: c2, between: [gbx@end, shft2@start], model: flange,
     geometry: {y: 5e8 N/m, z: 5e8 N/m, x: 5e8 N/m, rz: 1e5 N*m/rad, ry: 1e5 N*m/rad, rx: 2.5e5 N*m/rad}}
  - {name: c3, between: [shft2@end, tqt@start], model: flange,
     geometry: {y: 5e8 N/m, z: 5e8 N/m, x: 5e8 N/m, rz: 1e5 N*m/rad, ry: 1e5 N*m/rad, rx: 1.5e5 N*m/rad}}
  - {name: c4, between: [tqt@end, shft3@start], model: flange,
     geometry: {y: 5e8 N/m, z: 5e8 N/m, x: 5e8 N/m, rz: 1e5 N*m/rad, ry: 1e5 N*m/rad, rx: 1.5e5 N*m/rad}}
  - {name: c5, between: [shft3@end, spindle@start], model: ujoint, misalignment_angle: 2 deg, phase: 0 deg}
  - {name: c6, between: [spindle@end, shft4@start], model: flex_disk, material: giubo,
     geometry: {outer_radius: 100 mm, inner_radius: 40 mm, thickness: 12 mm}}
  - {name: c7, between: [shft4@end, pb@start], model: flex_disk, material: giubo,
     geometry: {outer_radius: 100 mm, inner_radius: 40 mm, thickness: 12 mm}}
  # fig. 18: c8 - hub - c9 is the engine coupling: a double-flex disc coupling, the hub its spacer.
  # An engine on soft mounts must be free to tilt and offset against the pillow-block
  # shaft, and two disc packs with a spacer give exactly that (a single pack takes no
  # parallel offset): radially, axially and torsionally stiff, soft in bending. With
  # 1e5 N*m/rad in ry/rz (the stiff-flange value) the crank tilted only 0.35 rad per rad
  # of block pitch, so the flywheel's gyroscopics never reached the block (report fig.
  # 18 not reproduced). ry/rz = 1e3 N*m/rad per pack is CALIBRATED: it sets the block
  # pitch mode at 0 rpm to the hammer test's 50 Hz (49.3 Hz; 300 -> ~47, 3e3 -> ~54 Hz).
  # The axial term stays stiff: it holds the block fore-aft (the bushings alone, 1.3e5
  # N/m axially each, would put a fore-aft mode at ~18 Hz, below the measured first mode).
  - {name: c8, between: [pb@end, hub@start], model: flange,
     geometry: {y: 5e8 N/m, z: 5e8 N/m, x: 5e8 N/m, rz: 1e3 N*m/rad, ry: 1e3 N*m/rad, rx: 2e5 N*m/rad}}
  - {name: c9, between: [hub@end, crank@start], model: flange,
     geometry: {y: 5e8 N/m, z: 5e8 N/m, x: 5e8 N/m, rz: 1e3 N*m/rad, ry: 1e3 N*m/rad, rx: 2e5 N*m/rad}}
bodies:
  - name: engine_block
    mass: 30 kg
    # fig. 18: CG 40 mm above the crank axis (ASSUMED by arithmetic): about 2/3 of a horizontal-shaft
    # single's mass (crankcase, crankshaft, flywheel cover, starter, base) sits around the
    # crank axis and 1/3 (inclined cylinder, head, carburettor, tank) ~0.12 m above it:
    # 0.12 m / 3 = 0.04 m. (0.12 m put the whole block mass above it: the driveline holds
    # the crank axially, so the block pitched about the crank axis with I_yy + m h^2 =
    # 0.88 kg*m^2 against 0.40 in yaw, and pitch and yaw could never come together.)
    center_of_gravity: [2.21 m, 0 m, 0.04 m]
    # fig. 18: I_zz from the engine's envelope (Honda GX160 class, 312 x 362 x 346 mm along
    # the crank x across x high): a box's I_zz / I_yy = (312^2 + 362^2) / (312^2 + 346^2)
    # = 1.05, so I_zz = 1.05 * 0.45 = 0.47 kg*m^2 (was 0.40: yaw inertia below pitch, unlike
    # the box). I_xx is kept at 0.35: the box's 1.16 * 0.45 = 0.52 would put the roll mode at
    # 112 Hz, and mounts x1.3 move it into the 125-131 Hz cluster of shaft modes.
    inertia: {xx: 0.35, yy: 0.45, zz: 0.47}
    mounts:
      - {name: m1, at: [2.14 m, 0.17 m, 0.05 m], model: cylindrical_bushing, material: rubber,
         geometry: {outer_radius: 50 mm, inner_radius: 4 mm, length: 40 mm, axis: x},
         damping: {x: 100 N*s/m, y: 400 N*s/m, z: 400 N*s/m}}
      - {name: m2, at: [2.14 m, -0.17 m, 0.05 m], model: cylindrical_bushing, material: rubber,
         geometry: {outer_radius: 50 mm, inner_radius: 4 mm, length: 40 mm, axis: x},
         damping: {x: 100 N*s/m, y: 400 N*s/m, z: 400 N*s/m}}
      - {name: m3, at: [2.28 m, 0.17 m, 0.05 m], model: cylindrical_bushing, material: rubber,
         geometry: {outer_radius: 50 mm, inner_radius: 4 mm, length: 40 mm, axis: x},
         damping: {x: 100 N*s/m, y: 400 N*s/m, z: 400 N*s/m}}
      - {name: m4, at: [2.28 m, -0.17 m, 0.05 m], model: cylindrical_bushing, material: rubber,
         geometry: {outer_radius: 50 mm, inner_radius: 4 mm, length: 40 mm, axis: x},
         damping: {x: 100 N*s/m, y: 400 N*s/m, z: 400 N*s/m}}
engine: {cylinders: 1, strokes: 4}
operating_range: {min: 1500 rpm, max: 4000 rpm}
sensors:
  - {name: pb_y, at: pb@75 mm, direction: y}
  - {name: pb_z, at: pb@75 mm, direction: z}
  - {name: block_y, at: engine_block, direction: y}
  - {name: block_z, at: engine_block, direction: z}
  - {name: block_x, at: engine_block, direction: x}
  # An accelerometer on the block's top face, front corner (assumed position): it also
  # sees the block's pitch and yaw, as the hammer-test accelerometers did.
  - {name: block_face_z, at: engine_block, direction: z, point: [2.30 m, 0.12 m, 0.28 m]}
