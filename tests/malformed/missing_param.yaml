# problem: transfer_function requires `num`
# path: blocks.tf.params.num
# expect: parameter 'num' is required
name: missing_param
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  tf: {type: transfer_function, params: {den: [1.0, 1.0]}}
connections:
  - {from: src.y, to: tf.u}
