# problem: --set g.k=true gives a boolean for a number (the file itself is valid)
# args: --set g.k=true
# path: blocks.g.params.k
# expect: true/false is not a number
# expect: --set g.k
name: set_bool_as_number
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
