# problem: the second log pattern matches no signal
# path: log[1]
# expect: log pattern 'car.*' matches no signal
name: log_pattern_unmatched
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
connections:
  - {from: src.y, to: g.u}
log: ["g.*", "car.*"]
