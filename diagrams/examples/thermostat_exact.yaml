# yaml-language-server: $schema=../schema/diagram.schema.json
# A thermostat whose relay switches at the crossing itself (relay exact: true, zero-crossing events).
#
#   room      x' = (P u - (x - x_amb)) / tau     x: room temperature (degC), u: heater on (1) or off (0)
#             P = 25 K (the heater's rise at steady state), x_amb = 10 degC, tau = 600 s, x(0) = 15
#   relay     on when 20 - x rises through 0.5 (x falls through 19.5), off when it falls through
#             -0.5 (x rises through 20.5); u(0) = 5 is already beyond 0.5: on at t = 0+
#
# Between switches x relaxes exponentially towards x_amb + P u, so every switching time is known
# in closed form: the first heating lasts tau ln((35 - 15) / (35 - 20.5)), then each cooling
# tau ln((20.5 - 10) / (19.5 - 10)) = 60.02 s and each heating tau ln((35 - 19.5) / (35 - 20.5))
# = 40.01 s. The relay's outputs switches and t_switch count them and hold the last one's time;
# tests/blocks/test_events.py checks them against these formulas to 1e-9 s.
#
#   blockrun diagrams/examples/thermostat_exact.yaml
#   blockrun draw diagrams/examples/thermostat_exact.yaml -o diagrams/examples/thermostat_exact.svg
name: thermostat_exact
description: a relay thermostat that switches at the located crossing (events), a first-order room
sim: {t_end: 1200.0, dt: 1.0, solver: rk4}

blocks:
  setpoint: {type: constant, params: {value: 20.0}}       # degC
  ambient:  {type: constant, params: {value: 10.0}}       # degC
  err:      {type: sum, params: {signs: "+-"}}            # setpoint - x
  heater:   {type: relay, params: {switch_on: 0.5, switch_off: -0.5, on_value: 1.0, off_value: 0.0, exact: true}}
  power:    {type: gain, params: {k: 25.0}}               # P u (K)
  net:      {type: sum, params: {signs: "++-"}}           # P u + x_amb - x
  rate:     {type: gain, params: {k: 0.0016666666666666668}}  # 1 / tau, tau = 600 s
  room:     {type: integrator, params: {x0: 15.0}}

connections:
  - {from: setpoint.y, to: err.u1}
  - {from: room.y, to: err.u2}
  - {from: err.y, to: heater.u}
  - {from: heater.y, to: power.u}
  - {from: power.y, to: net.u1}
  - {from: ambient.y, to: net.u2}
  - {from: room.y, to: net.u3}
  - {from: net.y, to: rate.u}
  - {from: rate.y, to: room.u}

views:
  - {name: temperature, signals: [setpoint.y, room.y]}
  - {name: heater, signals: [heater.y, heater.switches]}
