# A valid subsystem: y = k u.
name: ctrl
blocks:
  g: {type: gain, params: {k: 2.0}}
inputs: {u: g.u}
outputs: {y: g.y}
