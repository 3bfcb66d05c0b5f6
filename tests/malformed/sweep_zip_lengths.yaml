# problem: a zip sweep whose lists have different lengths (3 and 2)
# path: sweep.params
# expect: different lengths
# expect: g.k: 3
# expect: src.after: 2
name: sweep_zip_lengths
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
sweep:
  mode: zip
  params:
    g.k: [1.0, 2.0, 3.0]
    src.after: [1.0, 2.0]
