# yaml-language-server: $schema=../schema/diagram.schema.json
# diagrams/fig4.yaml (the tuned preset, where the figure is described) with the paper's numbers.
# The printed numbers (b0 = 0.15, w = 0.5 rad/s, rho = 200, no envelope threshold,
# road noise of unit intensity) with only the fixes the equations need to be well defined (the
# corrected ESO sign and fal zone, the abs-MIT rule, the Butterworth envelope: the block defaults).
# Parameters the paper does not print keep the tuned values. See docs/reproduction.md.
#
#   blockrun diagrams/paper/fig4.yaml
name: fig4_paper
description: peak and RMS |f| (ESO z3) vs bump height, closed loop with alpha = 0 (linear plant, paper preset)
sim: {t_end: 4.0, dt: 0.0002, solver: rk4, seed: 1}

blocks:
  road: {type: bump_road, params: {bumps: [1.0], h: 0.1, length: 5.0, v: 15.0}}
  car:  {type: quarter_car}
  ctrl: {type: subsystem, file: ../subsystems/adaptive_adrc.yaml,
         params: {b0: 0.15, eso.w: 0.5, nlsef.w: 0.5,    # printed ADRC numbers
                  mit.rho: 200.0, env.threshold: 0.0,
                  alpha_sw.fixed: 0.0}}                 # alpha = 0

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
