# problem: --set names a block that is not in the diagram (the file itself is valid)
# args: --set nosuch.k=1
# path: blocks
# expect: --set nosuch.k: no block 'nosuch'
name: set_unknown_block
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
