# yaml-language-server: $schema=schema/diagram.schema.json
# The LQG anchor on Fig. 9's road, on the nonlinear electro-hydraulic quarter car, through the
# force loop as fig9.yaml uses it for the ADRC's force: the LQG's force u is the force command
# F_ref of the inner loop, which turns it into the valve voltage (its load-flow feed-forward
# reads the strut velocity from the car, an ideal strut velocity sensor). The LQG itself sees
# only the three noisy sensors and is designed on the LINEAR car (blocks/lqg.py): the actuator's
# lag and the hydraulics are not in its model. Passive baseline: the linear car, u = 0.
#
#   blockrun diagrams/lqg_fig9.yaml
name: lqg_fig9
description: random road + bumps at 7, 9, 11 s, 20 s; passive vs LQG force through the force loop on the hydraulic plant
sim: {t_end: 20.0, dt: 0.0002, solver: rk4, seed: 1}

blocks:
  iso:     {type: iso8608_road, params: {Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 0.5}}
  bumps:   {type: bump_road, params: {bumps: [7.0, 9.0, 11.0], h: 0.1, length: 5.0, v: 15.0}}
  road:    {type: sum, params: {signs: "++"}}
  car:     {type: hydraulic_quarter_car, params: {Ps: 1.03425e+7}}
  loop:    {type: hydraulic_force_loop, params: {Ps: 1.03425e+7}}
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
  - {from: ctrl.u, to: loop.F_ref}
  - {from: car.dP, to: loop.dP}
  - {from: car.zs_dot, to: loop.zs_dot}
  - {from: car.zus_dot, to: loop.zus_dot}
  - {from: loop.u, to: car.u}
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
  - {name: force command and actuator force (N), signals: [ctrl.u, car.force]}
  - {name: road and its estimate (m), signals: [road.y, ctrl.zr]}
