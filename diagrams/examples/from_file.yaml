# yaml-language-server: $schema=../schema/diagram.schema.json
# A first-order lag driven by a setpoint read from a file: tau x' = u - x, u from
# data/step_profile.csv (0 until 0.5 s, then 1, 0.25 from 1.5 s, -0.5 from 2.5 s), held between
# samples (zoh) and read once per step (sample_time: 0), so the steps switch exactly on the grid.
# tau = 0.2 s: after each switch x approaches the new u as exp(-t / tau).
#
#   blockrun diagrams/examples/from_file.yaml
#   blockrun draw diagrams/examples/from_file.yaml -o diagrams/examples/from_file.svg
name: from_file
description: first-order lag driven by a step profile read from a CSV file
sim: {t_end: 4.0, dt: 0.001, solver: rk4, seed: 1}

blocks:
  setpoint: {type: from_file, params: {file: data/step_profile.csv, columns: [u], interpolation: zoh, sample_time: 0.0}}
  err:      {type: sum, params: {signs: "+-"}}          # u - x
  rate:     {type: gain, params: {k: 5.0}}              # 1 / tau
  x:        {type: integrator}

connections:
  - {from: setpoint.u, to: err.u1}
  - {from: x.y, to: err.u2}
  - {from: err.y, to: rate.u}
  - {from: rate.y, to: x.u}

views:
  - {name: setpoint and response, signals: [setpoint.u, x.y]}
