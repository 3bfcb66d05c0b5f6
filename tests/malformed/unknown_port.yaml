# problem: the gain has no output port `yy` (typo of y)
# path: connections[1].from
# expect: no output port 'yy'
# expect: did you mean 'y'?
name: unknown_port
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.yy, to: i.u}
