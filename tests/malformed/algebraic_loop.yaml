# problem: g1 -> g2 -> s -> g1 with no state in between: an algebraic loop; every port on it is named
# path: connections[1]
# expect: algebraic loop
# expect: g1.u
# expect: g1.y
# expect: g2.u
# expect: g2.y
# expect: s.u2
# expect: s.y
# expect: integrator
# absent: src.y
# absent: s.u1
# absent: out.u
# absent: , is connected
name: algebraic_loop
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  s: {type: sum, params: {signs: "+-"}}
  g1: {type: gain, params: {k: 2.0}}
  g2: {type: gain, params: {k: 0.5}}
  out: {type: integrator}
connections:
  - {from: src.y, to: s.u1}
  - {from: s.y, to: g1.u}
  - {from: g1.y, to: g2.u}
  - {from: g2.y, to: s.u2}
  - {from: g1.y, to: out.u}
