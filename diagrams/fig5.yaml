# yaml-language-server: $schema=schema/diagram.schema.json
# Fig. 5 of the paper: the adaptive ADRC (subsystems/adaptive_adrc.yaml) closing the loop around
# the linear quarter car on the random road plus bumps (as in fig9_linear.yaml, without the passive
# baseline). It is the source of diagrams/fig5.svg:
#
#   blockrun draw diagrams/fig5.yaml --layers flow -o diagrams/fig5.svg
name: fig5
description: the paper's Fig. 5, the adaptive ADRC on the linear quarter car (road + bumps)
sim: {t_end: 20.0, dt: 0.0002, solver: rk4, seed: 1}

blocks:
  iso:   {type: iso8608_road, params: {Gq: 5.12e-4, n0: 0.1, v: 15.0, intensity: 0.5}}
  bumps: {type: bump_road, params: {bumps: [7.0, 9.0, 11.0], h: 0.1, length: 5.0, v: 15.0}}
  road:  {type: sum, params: {signs: "++"}}
  car:   {type: quarter_car}
  ctrl:  {type: subsystem, file: subsystems/adaptive_adrc.yaml}

connections:
  - {from: iso.zr, to: road.u1}
  - {from: bumps.zr, to: road.u2}
  - {from: road.y, to: car.zr}
  - {from: ctrl.u, to: car.u}
  - {from: car.zs_ddot, to: ctrl.zs_ddot}
  - {from: car.zus_ddot, to: ctrl.zus_ddot}
  - {from: car.deflection, to: ctrl.deflection}
