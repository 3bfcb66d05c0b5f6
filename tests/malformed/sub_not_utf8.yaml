# problem: the subsystem file is not UTF-8 text; the message names the subsystem file and the parent's `file:` key
# path: blocks.ctrl.file
# expect: sub/not_utf8.yaml
# expect: UTF-8
name: sub_not_utf8
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem, file: sub/not_utf8.yaml}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.y, to: i.u}
