# problem: --set gives the gain a value that is not a number (the file itself is valid)
# args: --set g.k=abc
# path: blocks.g.params.k
# expect: 'abc'
name: set_bad_value
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
