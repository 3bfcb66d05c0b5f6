# problem: the diagram name leads out of the output folder (out/<name> would be ../../somewhere)
# path: name
# expect: letters, digits and underscores
# expect: ../../somewhere
name: ../../somewhere
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
