# yaml-language-server: $schema=schema/diagram.schema.json
# Fig. 7 of the paper: the ISO 8608 random road (comfort test), linear quarter car.
# One run gives both of the paper's lines: the passive car (u = 0, blue) and the adaptive ADRC
# car (red) on the same road. Tuned preset; the printed numbers are in paper/fig7.yaml.
#
#   blockrun diagrams/fig7.yaml
name: fig7
description: ISO 8608 random road, 54 km/h, 10 s; passive vs adaptive ADRC (linear plant, tuned)
sim: {t_end: 10.0, dt: 0.0002, solver: rk4, seed: 1}   # RK4 at 0.2 ms, Kalman filter at 1 ms

blocks:
  road:    {type: iso8608_road, params: {Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 0.5}}
  car:     {type: quarter_car}                      # adaptive ADRC (red)
  passive: {type: quarter_car}                      # spring + damper only (blue)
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

views:
  - {name: body acceleration (m/s^2), signals: [passive.zs_ddot, car.zs_ddot]}
  - {name: suspension deflection (m), signals: [passive.deflection, car.deflection]}
  - {name: alpha, signals: [ctrl.alpha]}
  - {name: road (m), signals: [road.zr]}
