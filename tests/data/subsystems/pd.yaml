name: pd
description: u = -(kp x + kd v); exposes the measurement inputs and the force output.
blocks:
  kp: {type: gain, params: {k: 4.0}}
  kd: {type: gain, params: {k: 2.0}}
  s: {type: sum, params: {signs: "--"}}
  inner: {type: subsystem, file: unity.yaml}
connections:
  - {from: kp.y, to: s.u1}
  - {from: kd.y, to: s.u2}
  - {from: s.y, to: inner.u}
inputs:
  x: kp.u
  v: [kd.u]
outputs:
  u: inner.y
  u_raw: s.y
