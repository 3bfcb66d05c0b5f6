# yaml-language-server: $schema=schema/diagram.schema.json
# Fig. 9 of the paper: the random road plus bumps, on the nonlinear electro-hydraulic quarter car.
# ISO 8608 road (54 km/h) with 0.1 m bumps (5 m long) starting at 7, 9 and 11 s; 20 s in all.
# The controlled car is hydraulic: the ADRC output is a force command that an inner force loop
# turns into the valve voltage (paper-notes, hydraulic input; the paper's literal wiring is in
# paper/fig9.yaml). The loop's load-flow feed-forward reads the strut velocity from the car
# (an ideal strut velocity sensor); the ADRC itself sees only the three noisy sensors.
# The passive baseline (blue) is the linear spring + damper car, u = 0, on the same road.
#
#   blockrun diagrams/fig9.yaml
name: fig9
description: random road + bumps at 7, 9, 11 s, 20 s; passive vs adaptive ADRC on the hydraulic plant (tuned)
sim: {t_end: 20.0, dt: 0.0002, solver: rk4, seed: 1}

blocks:
  iso:     {type: iso8608_road, params: {Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 0.5}}
  bumps:   {type: bump_road, params: {bumps: [7.0, 9.0, 11.0], h: 0.1, length: 5.0, v: 15.0}}
  road:    {type: sum, params: {signs: "++"}}
  car:     {type: hydraulic_quarter_car, params: {Ps: 1.03425e+7}}
  loop:    {type: hydraulic_force_loop, params: {Ps: 1.03425e+7}}
  passive: {type: quarter_car}
  u0:      {type: constant, params: {value: 0.0}}
  ctrl:    {type: subsystem, file: subsystems/adaptive_adrc.yaml}

connections:
  - {from: iso.zr, to: road.u1}
  - {from: bumps.zr, to: road.u2}
  - {from: road.y, to: car.zr}
  - {from: road.y, to: passive.zr}
  - {from: u0.y, to: passive.u}
  - {from: ctrl.u, to: loop.F_ref}
  - {from: car.dP, to: loop.dP}
  - {from: car.zs_dot, to: loop.zs_dot}
  - {from: car.zus_dot, to: loop.zus_dot}
  - {from: loop.u, to: car.u}
  - {from: car.zs_ddot, to: ctrl.zs_ddot}
  - {from: car.zus_ddot, to: ctrl.zus_ddot}
  - {from: car.deflection, to: ctrl.deflection}

metrics:
  baseline: passive
  cars: [car]
  alpha: ctrl.alpha
  windows:
    plain: [0.0, 7.0]           # the random road before the bumps
    bumps: [7.0, 11.3333]       # while the bumps pass (first start to last end)
    after: [13.0, 20.0]         # the random road after them

views:
  - {name: body acceleration (m/s^2), signals: [passive.zs_ddot, car.zs_ddot]}
  - {name: suspension deflection (m), signals: [passive.deflection, car.deflection]}
  - {name: alpha, signals: [ctrl.alpha]}
  - {name: road (m), signals: [road.y]}
  - {name: actuator force (N), signals: [car.force, loop.error]}
