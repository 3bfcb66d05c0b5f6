# problem: the subsystem file does not exist; the path points at the parent's `file:` key
# path: blocks.ctrl.file
# expect: sub/no_such_file.yaml
# expect: check the path
name: sub_missing_file
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ctrl: {type: subsystem, file: sub/no_such_file.yaml}
connections:
  - {from: src.y, to: ctrl.u}
