# problem: the gain k is a string, not a number
# path: blocks.g.params.k
# expect: 'two'
name: param_wrong_type
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: two}}
connections:
  - {from: src.y, to: g.u}
