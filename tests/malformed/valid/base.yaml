# A valid diagram: every file in tests/malformed/ is this one (or with_sub.yaml) with one thing broken.
name: base
sim: {t_end: 0.1, dt: 0.01, solver: rk4, seed: 1}
blocks:
  src: {type: step, params: {t0: 0.0, after: 1.0}}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
