# A subsystem that includes loop_b.yaml, which includes this file again (used by sub_include_cycle.yaml).
name: loop_a
blocks:
  inner: {type: subsystem, file: loop_b.yaml}
