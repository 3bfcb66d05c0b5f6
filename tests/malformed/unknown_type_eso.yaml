# problem: block type 'eso' does not exist (the abbreviation of extended_state_observer)
# path: blocks.eso.type
# expect: unknown block type 'eso'
# expect: did you mean 'extended_state_observer'?
name: unknown_type_eso
sim: {t_end: 0.1, dt: 0.01}
blocks:
  y: {type: constant}
  u: {type: constant}
  eso: {type: eso}
connections:
  - {from: y.y, to: eso.y}
  - {from: u.y, to: eso.u}
