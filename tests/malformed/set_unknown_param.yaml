# problem: --set names a parameter the gain does not have (the file itself is valid)
# args: --set g.kk=1
# path: blocks.g.params.kk
# expect: unknown parameter 'kk'
# expect: did you mean 'k'?
name: set_unknown_param
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
