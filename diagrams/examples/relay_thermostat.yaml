# yaml-language-server: $schema=../schema/diagram.schema.json
# An on/off thermostat: a relay with hysteresis switches a 3 kW heater to keep a room in a 1 K band.
#
#   room      C theta' = P - theta / R     theta: temperature above ambient (K)
#             C = 1e5 J/K, R = 0.01 K/W:  theta' = -theta / 1000 + 1e-5 P,  theta(0) = 15 K
#   relay     P = 3000 W once 20 - theta >= 0.5 (theta <= 19.5 K), 0 W once 20 - theta <= -0.5
#             (theta >= 20.5 K); in between the heater stays as it was (hysteresis)
#
# After the warm-up the loop settles into a limit cycle between 19.5 and 20.5 K. With RC = 1000 s
# and P R = 30 K the exponential segments give its period exactly:
#   heating  RC ln((30 - 19.5) / (30 - 20.5)) = 100.1 s,  cooling  RC ln(20.5 / 19.5) = 50.0 s.
# The relay switches at step boundaries (dt = 0.1 s), so the simulated period is within a few dt.
#
#   blockrun diagrams/examples/relay_thermostat.yaml
#   blockrun draw diagrams/examples/relay_thermostat.yaml -o diagrams/examples/relay_thermostat.svg
name: relay_thermostat
description: relay with hysteresis keeps a first-order thermal plant in a 1 K band (limit cycle)
sim: {t_end: 2400.0, dt: 0.1, solver: rk4, seed: 1}

blocks:
  setpoint: {type: constant, params: {value: 20.0}}                  # K above ambient
  err:      {type: sum, params: {signs: "+-"}}                       # setpoint - theta
  heater:   {type: relay, params: {switch_on: 0.5, switch_off: -0.5, on_value: 3000.0, off_value: 0.0}}
  room:     {type: state_space, params: {A: [[-0.001]], B: [[1.0e-5]], C: [[1.0]], x0: [15.0]}}

connections:
  - {from: setpoint.y, to: err.u1}
  - {from: room.y, to: err.u2}
  - {from: err.y, to: heater.u}
  - {from: heater.y, to: room.u}

views:
  - {name: temperature, signals: [setpoint.y, room.y]}
  - {name: heater, signals: [heater.y]}
