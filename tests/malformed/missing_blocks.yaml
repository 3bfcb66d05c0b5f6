# problem: the required top-level key `blocks` is missing
# path: blocks
# expect: 'blocks' is required
name: missing_blocks
sim: {t_end: 0.1, dt: 0.01}
connections: []
