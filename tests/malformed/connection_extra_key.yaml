# problem: a connection has a key other than from/to
# path: connections[0].gain
# expect: unknown key 'gain'
name: connection_extra_key
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u, gain: 2.0}
