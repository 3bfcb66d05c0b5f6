# problem: a connection drives an output (g.y) as if it were an input
# path: connections[1].to
# expect: g.y is an output, not an input
# expect: from an output to an input
name: output_as_input
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  src2: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
  - {from: src2.y, to: g.y}
