# problem: --t-end is negative (the file itself is valid)
# args: --t-end -1
# path: -
# file: <command line>
# expect: --t-end
# expect: greater than 0
name: set_negative_t_end
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
