# problem: a block type holds escape sequences (colour, bell); they reach the terminal escaped
# path: blocks.g.type
# expect: unknown block type
# expect: \x1b[31m
# expect: \x07
name: control_chars_in_type
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: "\e[31mgain\a"}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
