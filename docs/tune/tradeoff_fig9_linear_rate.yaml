# The rate-detector departure (issue 13, docs/tradeoff.md): the adaptive variant only; its
# fixed-alpha rows are those of the tuned fig9_linear study (same ESO, NLSEF, Kalman numbers).
name: tradeoff_fig9_linear_rate
description: the rate-detector departure (adaptive only; fixed alpha as in the tuned preset)
diagram: ../../diagrams/tuned/fig9_linear_rate.yaml
seeds:
  train: [1, 20]
  test: [1000, 1099]
switch:
  fixed_alpha: [ctrl.alpha_sw.fixed]
variants:
  adaptive: {}
reference: adaptive
windows:
  plain: [0.0, 7.0]
  bumps: bumps
measures: [rms_acc, rms_acc_wk, rms_defl, peak_defl, rms_tyre, mean_alpha, max_alpha]
objective: {plain.rms_acc_wk: 1.0, bumps.peak_defl: 1.0, all.rms_tyre: 0.5}
limits: {car.deflection: 0.2}
front: {comfort: plain.rms_acc_wk, deflection: bumps.peak_defl, tyre: all.rms_tyre}
chunk: 100
