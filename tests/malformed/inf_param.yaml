# problem: the step's value after t0 is .inf; only parameters that declare it may take infinity
# path: blocks.src.params.after
# expect: finite
# expect: inf
name: inf_param
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step, params: {after: .inf}}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
