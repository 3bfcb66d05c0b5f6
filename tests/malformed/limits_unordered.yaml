# problem: a limits: entry whose lower bound is above its upper bound
# path: limits
# expect: lower bound 1 must be below the upper -1
name: limits_unordered
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
limits:
  i.y: [1.0, -1.0]
