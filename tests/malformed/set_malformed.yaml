# problem: --set without '=' (the file itself is valid)
# args: --set g.k
# path: -
# file: <command line>
# expect: is not of the form block.param=value
# expect: e.g. --set
name: set_malformed
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
