# problem: the block g is declared twice; the second would silently replace the first
# path: blocks.g
# expect: duplicate key 'g'
# expect: also at line 9
name: duplicate_block
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
  g: {type: gain, params: {k: 3.0}}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
