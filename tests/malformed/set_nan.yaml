# problem: --set g.k=.nan (the file itself is valid)
# args: --set g.k=.nan
# path: blocks.g.params.k
# expect: finite
name: set_nan
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
