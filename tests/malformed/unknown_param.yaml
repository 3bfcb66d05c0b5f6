# problem: gain has no parameter `kk` (typo of k)
# path: blocks.g.params.kk
# expect: unknown parameter 'kk'
# expect: did you mean 'k'?
name: unknown_param
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {kk: 2.0}}
connections:
  - {from: src.y, to: g.u}
