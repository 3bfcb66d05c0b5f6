# problem: a sweep range with num: 0 (the message must be about num, not 'should be a valid list')
# path: sweep.params.g.k.num
# expect: greater than or equal to 1
# absent: valid list
name: sweep_range_bad_num
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
sweep:
  params:
    g.k: {start: 0.0, stop: 1.0, num: 0}
