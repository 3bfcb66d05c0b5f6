# problem: a connection reads from an input (g.u) as if it were an output
# path: connections[1].from
# expect: g.u is an input, not an output
name: input_as_output
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.u, to: i.u}
