# problem: the sweep names a parameter `kk` that the gain does not have; the path points into sweep:
# path: sweep.params.g.kk
# expect: unknown parameter 'kk'
# expect: did you mean 'k'?
name: sweep_unknown_param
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
    g.kk: [1.0, 2.0]
