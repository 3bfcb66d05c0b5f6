# Written once with rerun-sdk 0.41.0 (the project's pin before 0.47):
#   BLOCKRUN_CACHE_DIR=... python -c 'import sys; from runner.cli import main; sys.exit(main(sys.argv[1:]))' \
#     tests/data/rerun041/rr041.yaml --out tests/data/rerun041 --no-plots
# rr041.rrd (the recording) and results.npz (the same run's arrays) are kept as they were written.
name: rr041
sim:
  t_end: 0.2
  dt: 0.001
  solver: rk4
blocks:
  s:
    type: sine
    params:
      frequency_hz: 3.0
  g:
    type: gain
    params:
      k: 2.0
  m:
    type: mux
    params:
      n: 2
  wk:
    type: wk_filter
connections:
- from: s.y
  to: g.u
- from: s.y
  to: m.u1
- from: g.y
  to: m.u2
- from: g.y
  to: wk.u
sweep:
  params:
    g.k:
    - 1.0
    - 3.0
description: a small recording written by rerun-sdk 0.41.0 (tests/test_rerun_compat.py
  reads it with the current rerun)
