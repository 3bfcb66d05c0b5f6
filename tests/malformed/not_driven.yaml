# problem: the input i.u is driven by nothing
# path: connections
# expect: input i.u is not connected
# expect: to: i.u
name: not_driven
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
