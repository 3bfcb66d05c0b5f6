# yaml-language-server: $schema=../schema/diagram.schema.json
# diagrams/fig9.yaml (the tuned preset, where the figure is described) with the paper's numbers.
# The printed numbers (b0 = 0.15, w = 0.5 rad/s, rho = 200, no envelope threshold,
# road noise of unit intensity) with only the fixes the equations need to be well defined (the
# corrected ESO sign and fal zone, the abs-MIT rule, the Butterworth envelope: the block defaults).
# Parameters the paper does not print keep the tuned values. See docs/reproduction.md.
#
#   blockrun diagrams/paper/fig9.yaml
name: fig9_paper
description: random road + bumps at 7, 9, 11 s, 20 s; passive vs adaptive ADRC on the hydraulic plant (paper preset)
sim: {t_end: 20.0, dt: 0.0002, solver: rk4, seed: 1}

blocks:
  iso:     {type: iso8608_road, params: {Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 1.0}}
  bumps:   {type: bump_road, params: {bumps: [7.0, 9.0, 11.0], h: 0.1, length: 5.0, v: 15.0}}
  road:    {type: sum, params: {signs: "++"}}
  car:     {type: hydraulic_quarter_car, params: {Ps: 1.0e+6}}     # Ps = 10 bar, as printed
  valve:   {type: gain, params: {k: 1.0}}   # Fig. 5 literally: the ADRC output is the valve voltage
  passive: {type: quarter_car}
  u0:      {type: constant, params: {value: 0.0}}
  ctrl:    {type: subsystem, file: ../subsystems/adaptive_adrc.yaml,
            params: {b0: 0.15, eso.w: 0.5, nlsef.w: 0.5,   # printed ADRC numbers
                     mit.rho: 200.0, env.threshold: 0.0}}                   # rho = 200, no threshold

connections:
  - {from: iso.zr, to: road.u1}
  - {from: bumps.zr, to: road.u2}
  - {from: road.y, to: car.zr}
  - {from: road.y, to: passive.zr}
  - {from: u0.y, to: passive.u}
  - {from: ctrl.u, to: valve.u}
  - {from: valve.y, to: car.u}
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
  - {name: actuator force (N), signals: [car.force]}
