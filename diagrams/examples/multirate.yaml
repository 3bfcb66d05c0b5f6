# yaml-language-server: $schema=../schema/diagram.schema.json
# A multirate sampled controller: a sensor sampled every 10 ms, a discrete integral controller
# updated every 50 ms, a continuous first-order plant P(s) = 1 / (0.5 s + 1) between them.
#
#   sensor   y_s(t) = y(t_j),  t_j = 0.01 j          (zero-order hold, 10 ms)
#   control  x[k+1] = x[k] + ki Ts (r - y_s(k Ts)),  u(t) = x[k] for k Ts <= t < (k+1) Ts  (50 ms)
#
# acc adds the new error to the held value; hold (a unit delay) stores it for the next period.
#
#   blockrun diagrams/examples/multirate.yaml
name: multirate
description: 10 ms sensor, 50 ms discrete integral controller, continuous first-order plant
sim: {t_end: 5.0, dt: 0.001, solver: rk4, seed: 1}

blocks:
  ref:    {type: step, params: {t0: 0.0, after: 1.0}}
  plant:  {type: transfer_function, params: {num: [1.0], den: [0.5, 1.0]}}
  sensor: {type: zero_order_hold, params: {sample_time: 0.01}}
  err:    {type: sum, params: {signs: "+-"}}
  ki:     {type: gain, params: {k: 0.1}}                       # ki Ts = 2 /s x 0.05 s
  acc:    {type: sum, params: {signs: "++"}}
  hold:   {type: unit_delay, params: {sample_time: 0.05}}

connections:
  - {from: ref.y, to: err.u1}
  - {from: sensor.y, to: err.u2}
  - {from: plant.y, to: sensor.u}
  - {from: err.y, to: ki.u}
  - {from: ki.y, to: acc.u1}
  - {from: hold.y, to: acc.u2}
  - {from: acc.y, to: hold.u}
  - {from: hold.y, to: plant.u}

views:
  - {name: output, signals: [ref.y, plant.y, sensor.y]}
  - {name: control, signals: [hold.y]}
