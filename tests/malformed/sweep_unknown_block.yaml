# problem: the sweep names a block `gg` that does not exist
# path: sweep.params.gg.k
# expect: names no block 'gg'
# expect: did you mean 'g.k'?
name: sweep_unknown_block
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
sweep:
  params:
    gg.k: [1.0, 2.0]
