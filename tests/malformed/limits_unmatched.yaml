# problem: a limits: pattern that matches no signal
# path: limits.nosuch.*
# expect: matches no signal
name: limits_unmatched
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
limits:
  nosuch.*: [-1.0, 1.0]
