# problem: the step dt is negative
# path: sim.dt
# expect: greater than 0
# expect: -0.01
name: negative_dt
sim: {t_end: 0.1, dt: -0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
