# problem: t_end is shorter than one step
# path: sim.t_end
# expect: shorter than one step
# expect: raise t_end or lower dt
name: t_end_below_dt
sim: {t_end: 0.005, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
