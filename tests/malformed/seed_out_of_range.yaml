# problem: the seed is 2^63, outside [0, 2^63)
# path: sim.seed
# expect: [0, 2^63)
name: seed_out_of_range
sim: {t_end: 0.1, dt: 0.01, seed: 9223372036854775808}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
