# problem: the connection drives ctrl.v, but the subsystem exposes only the input u
# path: connections[0].to
# expect: subsystem ctrl has no input 'v'
# expect: its inputs: u
name: sub_unknown_input
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem, file: sub/ctrl.yaml}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.v}
  - {from: ctrl.y, to: i.u}
