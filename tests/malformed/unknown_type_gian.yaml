# problem: block type 'gian' does not exist (typo of gain)
# path: blocks.g.type
# expect: unknown block type 'gian'
# expect: did you mean 'gain'?
name: unknown_type_gian
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gian, params: {k: 2.0}}
connections:
  - {from: src.y, to: g.u}
