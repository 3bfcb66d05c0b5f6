# problem: saturation lower limit above the upper limit
# path: blocks.sat.params
# expect: lower (1.0) must not exceed upper (-1.0)
name: saturation_order
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  sat: {type: saturation, params: {lower: 1.0, upper: -1.0}}
connections:
  - {from: src.y, to: sat.u}
