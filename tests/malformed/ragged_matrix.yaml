# problem: the state matrix A has rows of different lengths
# path: blocks.ss.params.A
# expect: A is ragged
# expect: row 2 has 1 entries, row 1 has 2
# absent: inhomogeneous
name: ragged_matrix
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  ss: {type: state_space, params: {A: [[0.0, 1.0], [-4.0]], B: [[0.0], [1.0]], C: [[1.0, 0.0]]}}
connections:
  - {from: src.y, to: ss.u}
