# problem: a sweep over sim.seed with values that are not integers
# path: sweep.params.sim.seed
# expect: 'one'
name: sweep_seed_not_int
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
sweep:
  params:
    sim.seed: [one, two]
