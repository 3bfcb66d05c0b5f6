# yaml-language-server: $schema=../schema/diagram.schema.json
# A PID loop on a transfer function, with the actuator limited by a saturation.
#
#   plant  P(s) = 1 / (s^2 + 3 s + 2)
#   PID    u = kp e + ki int(e) + kd s / (tf s + 1) e,   e = r - y
#   limit  u in [-5, 5] (the loop starts saturated: the integrator keeps winding up meanwhile)
#
# The integral action drives y to r = 1; the plant's DC gain 1/2 needs u = 2 at rest.
#
#   blockrun diagrams/examples/pid_tf.yaml
name: pid_tf
description: PID (filtered derivative) on a second-order transfer function, actuator saturation
sim: {t_end: 15.0, dt: 0.001, solver: rk4, seed: 1}

blocks:
  ref:   {type: step, params: {t0: 0.0, after: 1.0}}
  err:   {type: sum, params: {signs: "+-"}}
  kp:    {type: gain, params: {k: 8.0}}
  ki:    {type: gain, params: {k: 4.0}}
  int:   {type: integrator}
  kd:    {type: transfer_function, params: {num: [1.0, 0.0], den: [0.05, 1.0]}}   # kd = 1, tf = 0.05 s
  pid:   {type: sum, params: {signs: "+++"}}
  sat:   {type: saturation, params: {lower: -5.0, upper: 5.0}}
  plant: {type: transfer_function, params: {num: [1.0], den: [1.0, 3.0, 2.0]}}

connections:
  - {from: ref.y, to: err.u1}
  - {from: plant.y, to: err.u2}
  - {from: err.y, to: kp.u}
  - {from: err.y, to: int.u}
  - {from: int.y, to: ki.u}
  - {from: err.y, to: kd.u}
  - {from: kp.y, to: pid.u1}
  - {from: ki.y, to: pid.u2}
  - {from: kd.y, to: pid.u3}
  - {from: pid.y, to: sat.u}
  - {from: sat.y, to: plant.u}

views:
  - {name: output, signals: [ref.y, plant.y]}
  - {name: actuator, signals: [pid.y, sat.y]}
