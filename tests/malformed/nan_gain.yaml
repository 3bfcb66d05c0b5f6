# problem: the gain k is .nan; refused at load, not "diverged at t = 0" after the run
# path: blocks.g.params.k
# expect: finite
# expect: nan
# absent: diverged
name: nan_gain
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: .nan}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
