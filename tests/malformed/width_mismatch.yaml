# problem: a width-2 mux output drives the scalar gain input
# path: connections[2]
# expect: width mismatch
# expect: m.y has width 2
# expect: g.u expects 1
name: width_mismatch
sim: {t_end: 0.1, dt: 0.01}
blocks:
  a: {type: step}
  b: {type: step}
  m: {type: mux, params: {n: 2}}
  g: {type: gain}
connections:
  - {from: a.y, to: m.u1}
  - {from: b.y, to: m.u2}
  - {from: m.y, to: g.u}
