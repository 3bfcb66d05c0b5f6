# A subsystem whose exposed output names a port its gain does not have (used by sub_bad_exposed_output.yaml).
name: bad_exposed
blocks:
  g: {type: gain}
inputs: {u: g.u}
outputs: {y: g.yy}
