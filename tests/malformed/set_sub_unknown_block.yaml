# problem: --set ctrl.nosuch.k names no block inside the subsystem ctrl (the file itself is valid)
# args: --set ctrl.nosuch.k=1
# path: blocks
# expect: no block 'ctrl.nosuch'
name: set_sub_unknown_block
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step, params: {after: 1.0}}
  ctrl: {type: subsystem, file: sub/ctrl.yaml}
  i: {type: integrator}
connections:
  - {from: src.y, to: ctrl.u}
  - {from: ctrl.y, to: i.u}
