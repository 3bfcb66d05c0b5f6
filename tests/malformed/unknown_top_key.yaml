# problem: `conections` (typo) is not a top-level key
# path: conections
# expect: unknown key 'conections'
# expect: check its spelling
name: unknown_top_key
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
conections:
  - {from: src.y, to: g.u}
