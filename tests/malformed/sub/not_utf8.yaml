name: binary
blocks:
  g: {type: gain, params: {k: ÿş}}
inputs: {u: g.u}
outputs: {y: g.y}
