# problem: a subsystem block without `file:`
# path: blocks.ctrl
# expect: a subsystem needs `file:`
name: sub_no_file
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem}
connections:
  - {from: src.y, to: ctrl.u}
