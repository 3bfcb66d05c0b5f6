# problem: the integrator has no input port `x` (it has u)
# path: connections[1].to
# expect: no input port 'x'
# expect: its inputs: u
name: unknown_input_port
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.x}
