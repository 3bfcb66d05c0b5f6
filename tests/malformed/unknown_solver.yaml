# problem: there is no solver 'rk45' (the message lists the registered ones)
# path: sim.solver
# expect: rk45
# expect: rk4
name: unknown_solver
sim: {t_end: 0.1, dt: 0.01, solver: rk45}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
