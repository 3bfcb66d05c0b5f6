# yaml-language-server: $schema=../schema/diagram.schema.json
# A dead-time process under a discrete PI controller: the plant K / (T s + 1) sees the controller's
# output L = 0.3 s late (a transport delay); the controller samples the error every Ts = 50 ms.
#
#   plant      y' = (K v - y) / T,  K = 1, T = 1 s
#   dead time  v(t) = u(t - L),  v = 0 for t < L  (L = 6 periods: exact, no interpolation)
#   control    u[k] = u[k-1] + kp (e[k] - e[k-1]) + ki Ts e[k],  e[k] = r - y(k Ts),  kp = 1, ki = 1 /s
#              C(z) = ((kp + ki Ts) z - kp) / (z - 1),  held between samples
#
# Ti = kp / ki = T cancels the plant's pole: the loop crosses over at 1 rad/s, 73 degrees of phase
# margin left after the 17 degrees the dead time takes. Try --set dead_time.tau=1.2 (max_delay
# bounds it: 1.5 s) to see the margin go.
#
#   blockrun diagrams/examples/delay_loop.yaml
#   blockrun draw diagrams/examples/delay_loop.yaml -o diagrams/examples/delay_loop.svg
name: delay_loop
description: first-order plant behind a 0.3 s transport delay, discrete PI controller (50 ms)
sim: {t_end: 10.0, dt: 0.001, solver: rk4, seed: 1}

blocks:
  ref:       {type: step, params: {t0: 0.0, after: 1.0}}
  err:       {type: sum, params: {signs: "+-"}}
  pi:        {type: discrete_transfer_function, params: {num: [1.05, -1.0], den: [1.0, -1.0], sample_time: 0.05}}
  dead_time: {type: transport_delay, params: {tau: 0.3, max_delay: 1.5, initial_output: 0.0}}
  plant:     {type: transfer_function, params: {num: [1.0], den: [1.0, 1.0]}}

connections:
  - {from: ref.y, to: err.u1}
  - {from: plant.y, to: err.u2}
  - {from: err.y, to: pi.u}
  - {from: pi.y, to: dead_time.u}
  - {from: dead_time.y, to: plant.u}

views:
  - {name: output, signals: [ref.y, plant.y]}
  - {name: control, signals: [pi.y, dead_time.y]}
