# problem: this file uses itself as a subsystem (infinite recursion)
# path: blocks.me.file
# expect: includes itself
name: sub_includes_itself
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  me: {type: subsystem, file: sub_includes_itself.yaml}
connections: []
