# problem: sum signs may only hold '+' and '-'
# path: blocks.s.params.signs
# expect: only '+' and '-'
# expect: '+*'
name: sum_signs
sim: {t_end: 0.1, dt: 0.01}
blocks:
  a: {type: step}
  b: {type: step}
  s: {type: sum, params: {signs: "+*"}}
connections:
  - {from: a.y, to: s.u1}
  - {from: b.y, to: s.u2}
