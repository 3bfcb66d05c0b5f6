# problem: the file is not UTF-8 text (a 0xff byte in a value)
# path: -
# expect: UTF-8
name: not_utf8
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: ÿ}}
connections:
  - {from: src.y, to: g.u}
