name: unity
blocks:
  g: {type: gain, params: {k: 1.0}}
inputs:
  u: g.u
outputs:
  y: g.y
