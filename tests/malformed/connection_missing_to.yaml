# problem: a connection without `to`
# path: connections[0].to
# expect: 'to' is required
name: connection_missing_to
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y}
  - {from: src.y, to: g.u}
