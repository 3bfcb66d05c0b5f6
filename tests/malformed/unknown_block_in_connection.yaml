# problem: the connection names a block `gg` that is not declared (typo of g)
# path: connections[1].from
# expect: unknown block 'gg'
# expect: did you mean 'g'?
name: unknown_block_in_connection
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: gg.y, to: i.u}
