# problem: the subsystem override `nosuch.k` names no block of sub/ctrl.yaml; the path points at the parent's key
# path: blocks.ctrl.params.nosuch.k
# expect: nosuch
# expect: sub/ctrl.yaml
name: sub_bad_override
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem, file: sub/ctrl.yaml, params: {nosuch.k: 3.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.y, to: i.u}
