# yaml-language-server: $schema=../schema/diagram.schema.json
# DEPARTURE FROM THE PAPER (issue 13): fig9_linear_tuned.yaml with the rate detector
# (subsystems/adaptive_adrc_rate.yaml: alpha_dot = rho |z3'|), a fast envelope (wc = 40 rad/s) and
# threshold 1; rho = 0.0025, the largest of the probe (docs/tradeoff.md) that keeps the plain road
# quiet after the first second. It is NOT better than the tuned preset: objective 2.479 against
# 2.305 on train roads 1-3 (the start-up transient sets alpha to 1 near t = 0.1 s) and alpha
# reaches 0.3 before no bump's deflection peak. Kept as the starting point of a detector search.
# The ESO, NLSEF and Kalman numbers are the tuned preset's, so its fixed-alpha variants are the
# tuned preset's too.
name: fig9_linear_rate
description: random road + bumps; adaptive ADRC with the rate detector (departure, issue 13) on the linear plant
sim: {t_end: 20.0, dt: 0.0002, solver: rk4, seed: 1}
blocks:
  iso:
    type: iso8608_road
    params: {Gq: 0.000512, n0: 0.1, v: 15.0, intensity: 0.5}
  bumps:
    type: bump_road
    params:
      bumps: [7.0, 9.0, 11.0]
      h: 0.1
      length: 5.0
      v: 15.0
  road:
    type: sum
    params: {signs: ++}
  car: {type: quarter_car}
  passive: {type: quarter_car}
  u0:
    type: constant
    params: {value: 0.0}
  ctrl:
    type: subsystem
    file: ../subsystems/adaptive_adrc_rate.yaml
    params: {mit.rho: 0.0025, env.threshold: 1.0, env.wc: 40.0, eso.w: 5.402, nlsef.w: 2.099, kf.sigma_pseudo: 0.02111}
connections:
- {from: iso.zr, to: road.u1}
- {from: bumps.zr, to: road.u2}
- {from: road.y, to: car.zr}
- {from: road.y, to: passive.zr}
- {from: u0.y, to: passive.u}
- {from: ctrl.u, to: car.u}
- {from: car.zs_ddot, to: ctrl.zs_ddot}
- {from: car.zus_ddot, to: ctrl.zus_ddot}
- {from: car.deflection, to: ctrl.deflection}
metrics:
  baseline: passive
  cars: [car]
  alpha: ctrl.alpha
  windows:
    plain: [0.0, 7.0]
    bumps: [7.0, 11.3333]
    after: [13.0, 20.0]
views:
- name: body acceleration (m/s^2)
  signals: [passive.zs_ddot, car.zs_ddot]
- name: suspension deflection (m)
  signals: [passive.deflection, car.deflection]
- name: alpha
  signals: [ctrl.alpha]
- name: road (m)
  signals: [road.y]
