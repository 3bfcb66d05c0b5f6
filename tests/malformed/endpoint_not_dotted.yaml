# problem: a connection endpoint without a port (`src` instead of `src.y`)
# path: connections[0].from
# expect: not of the form block.port
name: endpoint_not_dotted
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src, to: g.u}
