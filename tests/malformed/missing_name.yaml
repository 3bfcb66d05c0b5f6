# problem: the required top-level key `name` is missing
# path: name
# expect: 'name' is required
# expect: add it
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
