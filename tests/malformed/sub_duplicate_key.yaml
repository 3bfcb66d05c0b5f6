# problem: the subsystem file repeats a key; the message names the subsystem file and its line
# path: blocks.g
# file: sub/duplicate_key.yaml
# expect: duplicate key 'g'
name: sub_duplicate_key
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem, file: sub/duplicate_key.yaml}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.y, to: i.u}
