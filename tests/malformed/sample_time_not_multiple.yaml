# problem: a Kalman filter sampled every 2.5 ms on a 1 ms runner step (dt does not divide it)
# path: blocks.kf.params
# expect: sample time 0.0025 s of kf is not a multiple of dt = 0.001 s
# expect: use a multiple of dt
name: sample_time_not_multiple
sim: {t_end: 0.1, dt: 0.001}
blocks:
  a1: {type: constant}
  a2: {type: constant}
  d: {type: constant}
  kf: {type: kalman_filter, params: {sample_time: 0.0025}}
connections:
  - {from: a1.y, to: kf.m1}
  - {from: a2.y, to: kf.m2}
  - {from: d.y, to: kf.m3}
