# A subsystem with the block g declared twice.
name: ctrl
blocks:
  g: {type: gain, params: {k: 2.0}}
  g: {type: gain, params: {k: 3.0}}
inputs: {u: g.u}
outputs: {y: g.y}
