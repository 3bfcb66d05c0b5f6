# problem: --set g=1 names a block but no parameter (the file itself is valid)
# args: --set g=1
# path: -
# file: <command line>
# expect: has no dot
# expect: --set g.k=1
name: set_no_dot
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
