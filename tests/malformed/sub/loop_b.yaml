# Includes loop_a.yaml: loop_a -> loop_b -> loop_a.
name: loop_b
blocks:
  inner: {type: subsystem, file: loop_a.yaml}
