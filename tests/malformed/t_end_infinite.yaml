# problem: t_end is infinite (the run could never end, and the result arrays cannot be allocated)
# path: sim.t_end
# expect: inf
name: t_end_infinite
sim: {t_end: .inf, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
