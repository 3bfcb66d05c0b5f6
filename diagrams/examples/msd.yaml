# yaml-language-server: $schema=../schema/diagram.schema.json
# A mass-spring-damper from generic blocks: m x'' + c x' + k x = F, F a unit step at t = 0.
# m = 2 kg (inv_m = 1/m), c = 0.8 N s/m, k = 30 N/m: x settles at F / k = 1/30 m.
#
#   blockrun diagrams/examples/msd.yaml
#   blockrun draw diagrams/examples/msd.yaml -o diagrams/examples/msd.svg
name: msd
description: mass-spring-damper from sum, gain and integrator blocks (step force)
sim: {t_end: 10.0, dt: 0.001, solver: rk4, seed: 1}

blocks:
  force: {type: step, params: {t0: 0.0, after: 1.0}}     # F (N)
  sum:   {type: sum, params: {signs: "+--"}}              # F - c v - k x
  inv_m: {type: gain, params: {k: 0.5}}                   # 1/m: the acceleration
  v:     {type: integrator}                               # x' (m/s)
  x:     {type: integrator}                               # x (m)
  c:     {type: gain, params: {k: 0.8}}
  k:     {type: gain, params: {k: 30.0}}

connections:
  - {from: force.y, to: sum.u1}
  - {from: c.y, to: sum.u2}
  - {from: k.y, to: sum.u3}
  - {from: sum.y, to: inv_m.u}
  - {from: inv_m.y, to: v.u}
  - {from: v.y, to: x.u}
  - {from: v.y, to: c.u}
  - {from: x.y, to: k.u}

views:
  - {name: position (m), signals: [x.y]}
  - {name: velocity (m/s), signals: [v.y]}
