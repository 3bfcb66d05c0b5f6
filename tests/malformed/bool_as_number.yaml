# problem: the gain k is a boolean; YAML reads `true` as a bool, which must not run as 1.0
# path: blocks.g.params.k
# expect: true/false is not a number
name: bool_as_number
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: true}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
