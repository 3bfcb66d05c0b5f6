# yaml-language-server: $schema=../schema/diagram.schema.json
# The test-signal sources, and a pid loop following a square-wave setpoint.
#
#   sweep   chirp: 0.5 sin(2 pi (0.1 t + (2 - 0.1) t^2 / (2 * 20)))    (0.1 Hz at t = 0 to 2 Hz at 20 s)
#   rise    ramp: 0.1 (t - 2) from t = 2 s
#   pulses  pulse: 1 for a quarter of every 4 s period from t = 1 s (switching at step boundaries)
#   setp    square: +-1, period 10 s (the setpoint: +1 until 5 s, -1 until 10 s, ...)
#   bits    prbs: order 7 (period 127 bits), 50 ms per bit, +-0.2
#   noise   white_noise: psd 1e-4 /Hz two-sided, sampled every 10 ms (variance psd / Ts = 0.01)
#   ctrl    pid on P(s) = 1 / (s^2 + 3 s + 2), limits +-2.5, back-calculation anti-windup
#
#   blockrun diagrams/examples/signal_sources.yaml
name: signal_sources
description: ramp, chirp, pulse, square, prbs and white noise sources; a pid loop on a square setpoint
sim: {t_end: 20.0, dt: 0.001, solver: rk4, seed: 5}

blocks:
  sweep:  {type: chirp, params: {amplitude: 0.5, f0: 0.1, f1: 2.0, t1: 20.0}}
  rise:   {type: ramp, params: {slope: 0.1, t0: 2.0}}
  pulses: {type: pulse, params: {amplitude: 1.0, period: 4.0, duty: 0.25, delay: 1.0}}
  setp:   {type: square, params: {amplitude: 1.0, period: 10.0}}
  bits:   {type: prbs, params: {order: 7, amplitude: 0.2, sample_time: 0.05}}
  noise:  {type: white_noise, params: {psd: 1.0e-4, sample_time: 0.01, seed: 7}}
  ctrl:
    type: pid
    params: {Kp: 6.0, Ki: 1.5, Kd: 0.5, N: 20.0, b: 0.6, c: 0.3, u_min: -2.5, u_max: 2.5,
             anti_windup: back_calculation, Kb: 2.0}
  plant:  {type: transfer_function, params: {num: [1.0], den: [1.0, 3.0, 2.0]}}

connections:
  - {from: setp.y, to: ctrl.r}
  - {from: plant.y, to: ctrl.y}
  - {from: ctrl.u, to: plant.u}

views:
  - {name: sources, signals: [sweep.y, rise.y, pulses.y, bits.y, noise.y]}
  - {name: loop, signals: [setp.y, plant.y, ctrl.u]}
