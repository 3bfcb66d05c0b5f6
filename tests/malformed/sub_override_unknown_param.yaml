# problem: the subsystem override `g.kk` names a parameter the inner gain does not have; the path points at the parent's key
# path: blocks.ctrl.params.g.kk
# expect: unknown parameter 'kk'
# expect: did you mean 'k'?
name: sub_override_unknown_param
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem, file: sub/ctrl.yaml, params: {g.kk: 3.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.y, to: i.u}
