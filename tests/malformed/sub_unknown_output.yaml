# problem: the connection reads ctrl.z, but the subsystem exposes only the output y
# path: connections[1].from
# expect: subsystem ctrl has no output 'z'
# expect: y
name: sub_unknown_output
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem, file: sub/ctrl.yaml}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.z, to: i.u}
