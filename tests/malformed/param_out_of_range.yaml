# problem: a step's switching time t0 must be >= 0
# path: blocks.src.params.t0
# expect: greater than or equal to 0
# expect: -1.0
name: param_out_of_range
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step, params: {t0: -1.0}}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
