# yaml-language-server: $schema=schema/diagram.schema.json
# Fig. 4 of the paper: the ESO's estimate of the total disturbance f against the amplitude of the
# road disturbance, for the closed loop regulating the body position (alpha held at 0).
# The road disturbance is the paper's (1 - cos) bump (5 m long at 54 km/h, starting at 1 s) with
# its height h swept from 1 cm to 10 cm; all ten variants run as one batch. alpha = 0 is imposed by
# the subsystem's alpha switch (alpha_sw.fixed = 0), so the adaptation chain is cut off.
#
#   blockrun diagrams/fig4.yaml
name: fig4
description: peak and RMS |f| (ESO z3) vs bump height, closed loop with alpha = 0 (linear plant, tuned)
sim: {t_end: 4.0, dt: 0.0002, solver: rk4, seed: 1}

blocks:
  road: {type: bump_road, params: {bumps: [1.0], h: 0.1, length: 5.0, v: 15.0}}
  car:  {type: quarter_car}
  ctrl: {type: subsystem, file: subsystems/adaptive_adrc.yaml,
         params: {alpha_sw.fixed: 0.0}}                 # alpha = 0

connections:
  - {from: road.zr, to: car.zr}
  - {from: ctrl.u, to: car.u}
  - {from: car.zs_ddot, to: ctrl.zs_ddot}
  - {from: car.zus_ddot, to: ctrl.zus_ddot}
  - {from: car.deflection, to: ctrl.deflection}

sweep:
  mode: grid
  params:
    road.h: [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10]

metrics:
  cars: [car]
  alpha: ctrl.alpha
  stats:
    f_peak: {signal: ctrl.f, stat: peak}             # max |f| over the run
    f_rms: {signal: ctrl.f, stat: rms, window: [1.0, 4.0]}
  fit:                                               # |f| against the swept amplitude
    x: road.h
    y: [f_peak, f_rms]

log: [road.zr, car.*, ctrl.f, ctrl.u, ctrl.alpha, ctrl.y]

views:
  - {name: estimated disturbance f (m/s^2), signals: [ctrl.eso.z3]}
  - {name: road (m), signals: [road.zr]}
  - {name: body acceleration (m/s^2), signals: [car.zs_ddot]}
