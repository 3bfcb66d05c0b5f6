# problem: log_every must be at least 1
# path: sim.log_every
# expect: greater than or equal to 1
name: log_every_zero
sim: {t_end: 0.1, dt: 0.01, log_every: 0}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
