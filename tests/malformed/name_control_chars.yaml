# problem: the diagram name holds a terminal escape sequence; the message shows it escaped
# path: name
# expect: letters, digits and underscores
# expect: \x1b[2J
name: "run\e[2Jx"
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
