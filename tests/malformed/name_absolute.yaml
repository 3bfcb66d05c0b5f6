# problem: the diagram name is an absolute path; out/<name> would write there
# path: name
# expect: letters, digits and underscores
# expect: /tmp/blockrun_name_absolute
name: /tmp/blockrun_name_absolute
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain, params: {k: 2.0}}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
