# yaml-language-server: $schema=../schema/diagram.schema.json
# A ball dropped from 1 m bounces with restitution 0.8 until its impact speed is below 0.2 m/s,
# then rests on the floor (an event-driven block: zero crossing, reset, modes).
#
#   flight    h'' = -9.81 m/s^2;  impact (h falling through 0): v := -0.8 v, the bounce counted
#   rest      an impact slower than v_rest = 0.2 m/s leaves the ball at h = 0, v = 0
#
# Closed form: the first impact at t1 = sqrt(2 h0 / g) = 0.4515 s with speed v1 = sqrt(2 g h0),
# then t(k+1) = t(k) + 2 e^k v1 / g; the impact speed e^(k-1) v1 falls below 0.2 m/s at the 15th
# impact (t = 3.905 s), where the ball comes to rest. Without v_rest the impacts would pile up
# before t1 + 2 e v1 / (g (1 - e)) = 4.063 s and the run would stop there as chattering.
# tests/blocks/test_events.py checks every impact time against the formula to 1e-9 s.
#
#   blockrun diagrams/examples/bouncing_ball.yaml
#   blockrun draw diagrams/examples/bouncing_ball.yaml -o diagrams/examples/bouncing_ball.svg
name: bouncing_ball
description: a ball bouncing on a floor with restitution 0.8 comes to rest (events, resets, modes)
sim: {t_end: 5.0, dt: 0.01, solver: rk4}

blocks:
  ball: {type: bouncing_ball, params: {g: 9.81, e: 0.8, h0: 1.0, v_rest: 0.2}}

views:
  - {name: height, signals: [ball.h]}
  - {name: velocity, signals: [ball.v]}
  - {name: bounces, signals: [ball.bounces, ball.resting]}
