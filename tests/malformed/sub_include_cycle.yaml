# problem: sub/loop_a.yaml includes sub/loop_b.yaml, which includes sub/loop_a.yaml again
# path: blocks.inner.file
# file: sub/loop_b.yaml
# expect: includes itself
name: sub_include_cycle
sim: {t_end: 0.1, dt: 0.01}
blocks:
  a: {type: subsystem, file: sub/loop_a.yaml}
connections: []
