# problem: a sweep range of 1e11 variants (the batch cannot be allocated); rejected at load, not by a MemoryError
# path: sweep.params.g.k.num
# expect: 100000000000
name: sweep_range_huge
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
    g.k: {start: 0.0, stop: 1.0, num: 100000000000}
