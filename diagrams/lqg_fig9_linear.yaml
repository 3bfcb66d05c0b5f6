# yaml-language-server: $schema=schema/diagram.schema.json
# The LQG anchor on Fig. 9's road (random road plus 0.1 m bumps at 7, 9, 11 s, 20 s), on the
# LINEAR quarter car, with the passive car beside it (as fig9_linear.yaml does for the ADRC).
# The controller sees only the ADRC's three noisy sensors: the two accelerometers (0.05 m/s^2
# per sample) and the deflection potentiometer (0.5 mm). `lqg` is the steady-state Kalman
# predictor on them plus the LQR gain of blocks/suspension_lqr.py, both discretised at 1 ms
# (docs/tradeoff.md, "The LQG anchor as a block"). The bumps are not in its road model.
#
#   blockrun diagrams/lqg_fig9_linear.yaml
#   blockrun diagrams/lqg_fig9_linear.yaml --set ctrl.w_defl=10     # a stiffer trade-off
name: lqg_fig9_linear
description: random road + bumps at 7, 9, 11 s, 20 s; passive vs LQG (three noisy sensors, 1 ms) on the linear plant
sim: {t_end: 20.0, dt: 0.0002, solver: rk4, seed: 1}

blocks:
  iso:     {type: iso8608_road, params: {Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 0.5}}
  bumps:   {type: bump_road, params: {bumps: [7.0, 9.0, 11.0], h: 0.1, length: 5.0, v: 15.0}}
  road:    {type: sum, params: {signs: "++"}}
  car:     {type: quarter_car}
  passive: {type: quarter_car}
  u0:      {type: constant, params: {value: 0.0}}
  acc_s:   {type: accelerometer, params: {std: 0.05}}
  acc_us:  {type: accelerometer, params: {std: 0.05}}
  pot:     {type: potentiometer, params: {std: 0.0005}}
  ctrl:    {type: lqg, params: {w_defl: 1.0, w_tyre: 1.0, sample_time: 0.001,
                                sigma_acc_s: 0.05, sigma_acc_us: 0.05, sigma_defl: 0.0005,
                                Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 0.5}}

connections:
  - {from: iso.zr, to: road.u1}
  - {from: bumps.zr, to: road.u2}
  - {from: road.y, to: car.zr}
  - {from: road.y, to: passive.zr}
  - {from: u0.y, to: passive.u}
  - {from: ctrl.u, to: car.u}
  - {from: car.zs_ddot, to: acc_s.a}
  - {from: car.zus_ddot, to: acc_us.a}
  - {from: car.deflection, to: pot.d}
  - {from: acc_s.m, to: ctrl.zs_ddot}
  - {from: acc_us.m, to: ctrl.zus_ddot}
  - {from: pot.m, to: ctrl.deflection}

metrics:
  baseline: passive
  cars: [car]

views:
  - {name: body acceleration (m/s^2), signals: [passive.zs_ddot, car.zs_ddot]}
  - {name: suspension deflection (m), signals: [passive.deflection, car.deflection]}
  - {name: tyre force (N), signals: [passive.tire_force, car.tire_force]}
  - {name: force (N), signals: [ctrl.u]}
  - {name: road and its estimate (m), signals: [road.y, ctrl.zr]}
