# yaml-language-server: $schema=../schema/study.schema.json
# The trade-off on Fig. 9 (hydraulic car): the adaptive controller against the same controller
# with alpha held fixed, every variant on every test road, the passive car on the same road.
#
#   blockrun study diagrams/studies/tradeoff_fig9.yaml [--workers 2] [--seeds 1000:1009]
#
# The seed varies the road AND the sensor noise: no block of the diagram pins its noise seed, so
# every stream derives from the run seed and the block's path.
# fixed_alpha holds alpha with the subsystem's alpha switch (ctrl.alpha_sw.fixed; null, the
# default, is the adaptive controller); the adaptation chain still runs, its output is not used.
name: tradeoff_fig9
description: adaptive ADRC against fixed alpha on Fig. 9's random road + bumps, hydraulic plant
diagram: ../fig9.yaml
seeds: {train: [1, 20], test: [1000, 1099]}     # inclusive; --seeds A:B overrides test
switch: {fixed_alpha: [ctrl.alpha_sw.fixed]}
variants:
  adaptive: {}
  alpha: {fixed_alpha: [0.0, 0.25, 0.5, 0.75, 1.0]}   # alpha_0, alpha_0.25, ..., alpha_1
reference: adaptive
windows: {plain: [0.0, 7.0], bumps: bumps}      # bumps: first start to last end of the bumps block
measures: [rms_acc, rms_acc_wk, rms_defl, peak_defl, rms_tyre, mean_alpha, max_alpha]
objective: {plain.rms_acc_wk: 1.0, bumps.peak_defl: 1.0, all.rms_tyre: 0.5}   # ratios to passive
limits: {car.deflection: 0.2}                   # strut travel beyond 0.2 m: the run has left any physical range
front: {comfort: plain.rms_acc_wk, deflection: bumps.peak_defl, tyre: all.rms_tyre}
chunk: 100                                      # seeds per chunk: one batch per variant (numpy batches get cheaper per scenario as they grow)
# blockrun tune: the ranges searched (issue 13; docs/tradeoff.md). [low, high, log]: on log10.
# The paper-faithful structure: only the printed blocks' numbers move (the detector's speed is
# env.wc, the LPF's tau and rho; the envelope's threshold; the observer and controller bandwidths;
# the Kalman filter's pseudo-measurement std).
tune:
  ctrl.mit.rho: [0.5, 20.0, log]
  ctrl.env.threshold: [0.5, 5.0]
  ctrl.env.wc: [2.0, 40.0, log]
  ctrl.eso.w: [1.5, 8.0, log]
  ctrl.nlsef.w: [1.0, 5.0]
  ctrl.kf.sigma_pseudo: [0.002, 0.1, log]
  ctrl.lpf.tau: [0.01, 0.3, log]
