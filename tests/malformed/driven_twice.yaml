# problem: the input i.u is driven by two outputs
# path: connections[2].to
# expect: input i.u is driven twice
# expect: g.y
# expect: use a sum block
name: driven_twice
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
  - {from: src.y, to: i.u}
