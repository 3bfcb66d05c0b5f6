# yaml-language-server: $schema=../schema/diagram.schema.json
# A tour of the library's signal blocks, each fed by two sines (s and c) so that every output can be
# checked against its formula on the recorded inputs (tests/test_library_tour.py does, under both
# backends). Nothing here is a model of anything: it shows how each block is declared.
#
#   blockrun diagrams/examples/library_tour.yaml
name: library_tour
description: the library's signal blocks side by side, each on two sines
sim: {t_end: 4.0, dt: 0.001, solver: rk4, seed: 1}

blocks:
  s:     {type: sine, params: {amplitude: 2.0, frequency_hz: 0.5}}
  c:     {type: sine, params: {amplitude: 1.0, frequency_hz: 0.3, phase: 1.0}}
  mag:   {type: abs}
  dz:    {type: dead_zone, params: {start: -0.5, end: 0.5}}
  q:     {type: quantizer, params: {interval: 0.25}}
  rate:  {type: rate_limiter, params: {rising: 1.5, falling: -3.0, initial_output: 0.0}}
  lo:    {type: min, params: {n: 2}}
  hi:    {type: max, params: {n: 2}}
  pick:  {type: switch, params: {criterion: ">=", threshold: 0.0}}      # s where c >= 0, else dz
  th:    {type: math, params: {function: tanh}}
  curve: {type: lookup_1d, params: {breakpoints: [-2.0, -1.0, 0.0, 1.0, 2.0], table: [4.0, 1.0, 0.0, 1.0, 4.0]}}
  map:   {type: lookup_2d, params: {row_breakpoints: [-2.0, 0.0, 2.0], col_breakpoints: [-1.0, 1.0],
                                    table: [[0.0, 1.0], [2.0, 3.0], [5.0, 4.0]]}}
  tau_k: {type: gain, params: {k: 0.1}}
  tau_0: {type: constant, params: {value: 0.25}}
  tau:   {type: sum, params: {signs: "++"}}                              # tau = 0.25 + 0.1 c: 0.15 .. 0.35 s
  late:  {type: variable_delay, params: {max_delay: 0.5, initial_output: 0.0}}
  filt:  {type: discrete_state_space, params: {A: [[0.9]], B: [[0.1]], C: [[1.0]], sample_time: 0.01}}

connections:
  - {from: s.y, to: mag.u}
  - {from: s.y, to: dz.u}
  - {from: s.y, to: q.u}
  - {from: s.y, to: rate.u}
  - {from: s.y, to: lo.u1}
  - {from: c.y, to: lo.u2}
  - {from: s.y, to: hi.u1}
  - {from: c.y, to: hi.u2}
  - {from: s.y, to: pick.u1}
  - {from: c.y, to: pick.u2}
  - {from: dz.y, to: pick.u3}
  - {from: s.y, to: th.u}
  - {from: s.y, to: curve.u}
  - {from: s.y, to: map.u1}
  - {from: c.y, to: map.u2}
  - {from: c.y, to: tau_k.u}
  - {from: tau_0.y, to: tau.u1}
  - {from: tau_k.y, to: tau.u2}
  - {from: s.y, to: late.u}
  - {from: tau.y, to: late.tau}
  - {from: s.y, to: filt.u}

views:
  - {name: inputs, signals: [s.y, c.y]}
  - {name: static, signals: [mag.y, dz.y, q.y, lo.y, hi.y, pick.y, th.y]}
  - {name: tables, signals: [curve.y, map.y]}
  - {name: dynamic, signals: [rate.y, late.y, filt.y]}
