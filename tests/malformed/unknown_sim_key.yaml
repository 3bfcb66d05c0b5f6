# problem: `tend` is not a key of sim:
# path: sim.tend
# expect: unknown key 'tend'
name: unknown_sim_key
sim: {tend: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
