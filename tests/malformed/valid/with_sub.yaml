# A valid diagram with a subsystem (../sub/ctrl.yaml exposes input u and output y).
name: with_sub
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step, params: {after: 1.0}}
  ctrl: {type: subsystem, file: ../sub/ctrl.yaml, params: {g.k: 3.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.y, to: i.u}
