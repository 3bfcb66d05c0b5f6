# problem: sweep mode must be grid or zip
# path: sweep.mode
# expect: 'grid' or 'zip'
name: sweep_bad_mode
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
sweep:
  mode: product
  params:
    g.k: [1.0, 2.0]
