# problem: a swept seed is 2^64, outside [0, 2^63)
# path: sweep.params.sim.seed
# expect: [0, 2^63)
name: seed_sweep_out_of_range
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
sweep:
  params: {sim.seed: [1, 18446744073709551616]}
