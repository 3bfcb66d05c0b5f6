# problem: a sweep value of g.k is .nan
# path: sweep.params.g.k
# expect: finite
name: nan_in_sweep
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
sweep:
  params: {g.k: [1.0, .nan, 3.0]}
