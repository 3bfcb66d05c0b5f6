# problem: sim.dt is given twice; YAML would silently keep the later one
# path: sim.dt
# expect: duplicate key 'dt'
# expect: also at line 8
name: duplicate_key
sim:
  t_end: 0.1
  dt: 0.01
  dt: 0.02
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
