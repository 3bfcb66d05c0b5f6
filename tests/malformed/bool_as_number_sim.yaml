# problem: sim.t_end is a boolean, not a number
# path: sim.t_end
# expect: true/false is not a number
name: bool_as_number_sim
sim: {t_end: true, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
