# problem: the subsystem file exposes an output `y: g.yy`, but its gain has no port yy
# path: outputs.y
# file: sub/bad_exposed.yaml
# expect: no output port 'yy'
# expect: did you mean 'y'?
name: sub_bad_exposed_output
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem, file: sub/bad_exposed.yaml}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.y, to: i.u}
