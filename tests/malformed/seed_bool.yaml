# problem: the seed is a boolean
# path: sim.seed
# expect: true/false is not a number
name: seed_bool
sim: {t_end: 0.1, dt: 0.01, seed: true}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
