# yaml-language-server: $schema=../schema/diagram.schema.json
# diagrams/fig9.yaml with the set `blockrun tune diagrams/studies/tradeoff_fig9.yaml` found (issue 13):
# differential evolution, population 8, 3 generations, seed 1,
# train seeds 1-3, t_end 12 s, dt 0.0005 s; mean objective on them 2.2940 (values rounded to 4 digits).
# Tuned: ctrl.mit.rho = 0.8617, ctrl.env.threshold = 3.649, ctrl.env.wc = 2.286, ctrl.eso.w = 5.402, ctrl.nlsef.w = 2.099, ctrl.kf.sigma_pseudo = 0.02111, ctrl.lpf.tau = 0.03443
name: fig9_tuned
description: random road + bumps at 7, 9, 11 s, 20 s; passive vs adaptive ADRC on the hydraulic plant (tuned) [tuned
  by blockrun tune]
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
  car:
    type: hydraulic_quarter_car
    params: {Ps: 10342500.0}
  loop:
    type: hydraulic_force_loop
    params: {Ps: 10342500.0}
  passive: {type: quarter_car}
  u0:
    type: constant
    params: {value: 0.0}
  ctrl:
    type: subsystem
    file: ../subsystems/adaptive_adrc.yaml
    params: {mit.rho: 0.8617, env.threshold: 3.649, env.wc: 2.286, eso.w: 5.402, nlsef.w: 2.099, kf.sigma_pseudo: 0.02111,
      lpf.tau: 0.03443}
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
- name: actuator force (N)
  signals: [car.force, loop.error]
