# yaml-language-server: $schema=../schema/diagram.schema.json
# The loop of pid_tf.yaml with the pid block in place of its gains, integrator, filter and saturation.
#
#   plant  P(s) = 1 / (s^2 + 3 s + 2)
#   PID    u = sat(Kp e + xi + Kd N (e - xd)),  xi' = Ki e,  xd' = N (e - xd),  e = r - y
#          Kp = 8, Ki = 4, Kd = 1, N = 20 (pid_tf's kd s / (0.05 s + 1)), b = c = 1
#   limit  u in [-5, 5], no anti-windup (the integral winds up while u is limited, as in pid_tf)
#
# Same signals as pid_tf.yaml (ctrl.u is its sat.y). Set anti_windup: back_calculation or
# clamping to see the overshoot that the wound-up integral causes shrink.
#
#   blockrun diagrams/examples/pid_block.yaml
name: pid_block
description: the pid block (filtered derivative, output limits) on a second-order transfer function
sim: {t_end: 15.0, dt: 0.001, solver: rk4, seed: 1}

blocks:
  ref:   {type: step, params: {t0: 0.0, after: 1.0}}
  ctrl:  {type: pid, params: {Kp: 8.0, Ki: 4.0, Kd: 1.0, N: 20.0, u_min: -5.0, u_max: 5.0, anti_windup: none}}
  plant: {type: transfer_function, params: {num: [1.0], den: [1.0, 3.0, 2.0]}}

connections:
  - {from: ref.y, to: ctrl.r}
  - {from: plant.y, to: ctrl.y}
  - {from: ctrl.u, to: plant.u}

views:
  - {name: output, signals: [ref.y, plant.y]}
  - {name: actuator, signals: [ctrl.u]}
