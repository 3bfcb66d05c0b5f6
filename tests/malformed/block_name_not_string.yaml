# problem: a block named by a number (YAML reads the key 1 as an integer); the path is blocks.1, not blocks[1].[key]
# path: blocks.1
# expect: string
# absent: [key]
name: block_name_not_string
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  1: {type: gain}
connections:
  - {from: src.y, to: 1.u}
