# yaml-language-server: $schema=schema/diagram.schema.json
# Fig. 8 of the paper: a sequence of road bumps (handling test), linear quarter car.
# Bumps h = 0.1 m, 5 m long at 54 km/h (1/3 s each), starting at 1, 4 and 7 s. Passive car (blue)
# and adaptive ADRC car (red) on the same road. Tuned preset; printed numbers in paper/fig8.yaml.
#
#   blockrun diagrams/fig8.yaml
name: fig8
description: three 0.1 m bumps at 1, 4, 7 s, 54 km/h, 10 s; passive vs adaptive ADRC (linear plant, tuned)
sim: {t_end: 10.0, dt: 0.0002, solver: rk4, seed: 1}

blocks:
  road:    {type: bump_road, params: {bumps: [1.0, 4.0, 7.0], h: 0.1, length: 5.0, v: 15.0}}
  car:     {type: quarter_car}
  passive: {type: quarter_car}
  u0:      {type: constant, params: {value: 0.0}}
  ctrl:    {type: subsystem, file: subsystems/adaptive_adrc.yaml}

connections:
  - {from: road.zr, to: car.zr}
  - {from: road.zr, to: passive.zr}
  - {from: u0.y, to: passive.u}
  - {from: ctrl.u, to: car.u}
  - {from: car.zs_ddot, to: ctrl.zs_ddot}
  - {from: car.zus_ddot, to: ctrl.zus_ddot}
  - {from: car.deflection, to: ctrl.deflection}

metrics:
  baseline: passive
  cars: [car]
  alpha: ctrl.alpha
  windows:                      # mean alpha in each window
    before: [0.0, 1.0]
    bumps: [1.0, 8.3333]
    after: [9.3333, 10.0]

views:
  - {name: body acceleration (m/s^2), signals: [passive.zs_ddot, car.zs_ddot]}
  - {name: suspension deflection (m), signals: [passive.deflection, car.deflection]}
  - {name: alpha, signals: [ctrl.alpha]}
  - {name: road (m), signals: [road.zr]}
