# yaml-language-server: $schema=../schema/diagram.schema.json
# DEPARTURE FROM THE PAPER (issue 13): adaptive_adrc.yaml with one change. The MIT rule reads the
# ESO's rate of the disturbance z3' (both inputs), so alpha_dot = rho |z3'| instead of
# rho sqrt(|T(f) T(f')|) with T_{K,w} = 0.1 / (0.1 s + 1); the low pass stays in the file but
# nothing reads it. Why: before a bump's deflection peak, z3' stands out of the random road more
# than f or the MIT output does (docs/tradeoff.md, separability). Everything else, including the
# defaults below, is adaptive_adrc.yaml's; presets set rho, the envelope and its threshold.
name: adaptive_adrc_rate
description: Sensors, Kalman filter, trade-off output, TD, ESO, NLSEF, DRS, LPF, MIT rule, envelope, saturation, alpha switch (Fig. 5)

inputs:
  zs_ddot: acc_s.a          # body acceleration (true), measured by the sprung-mass accelerometer
  zus_ddot: acc_us.a        # wheel acceleration (true)
  deflection: pot.d         # suspension deflection zs - zus (true), measured by the potentiometer

outputs:
  u: drs.u                  # control force (N)
  alpha: alpha_sw.y         # comfort/handling trade-off parameter in [0, 1]
  alpha_dot: mit.alpha_dot
  f: eso.z3                 # ESO estimate of the total disturbance (m/s^2)
  y: y.y                    # the regulated output zs - alpha zus (estimated)
  zs_hat: kf.zs
  zus_hat: kf.zus
  zs_dot_hat: kf.zs_dot
  zus_dot_hat: kf.zus_dot

# The paper's b0 is one number used twice (the ESO's model y'' = b0 u + f and the DRS's
# u = (u0 - z3) / b0): one parameter here, so `--set ctrl.b0=...` moves both.
params:
  b0: {default: 0.0279, unit: 1/kg, bounds: [0.0, null],
       description: "input gain b0 of the ESO and the DRS (paper: 0.15; tuned 1/ms + 1/mus)"}

blocks:
  acc_s:  {type: accelerometer, params: {std: 0.05}}       # no seed: the noise stream derives
  acc_us: {type: accelerometer, params: {std: 0.05}}       # from the run seed and the block path
  pot:    {type: potentiometer, params: {std: 0.0005}}
  kf:     {type: kalman_filter, params: {sample_time: 0.001, sigma_acc_s: 0.05, sigma_acc_us: 0.05,
                                         sigma_defl: 0.0005, sigma_pseudo: 0.01, p0: 1.0}}
  y:      {type: tradeoff_output}
  ref:    {type: constant, params: {value: 0.0}}     # v0 = 0: the TD only keeps the ADRC form
  td:     {type: tracking_differentiator, params: {r: 100.0}}
  eso:    {type: extended_state_observer, params: {w: 3.0, b0: $b0, delta: 0.01}}
  nlsef:  {type: nlsef, params: {w: 2.0, gamma1: 0.75, gamma2: 1.5, eta: 0.01}}
  drs:    {type: disturbance_rejection, params: {b0: $b0}}
  lpf:    {type: low_pass, params: {K: 0.1, tau: 0.1}}   # T_{K,w}; y_dot = T(f)' = T(f')
  mit:    {type: mit_rule, params: {rho: 2.0}}
  env:    {type: envelope, params: {wc: 4.0, order: 2, threshold: 2.3}}
  sat:    {type: saturation, params: {lower: 0.0, upper: 1.0}}
  alpha_sw: {type: fixed_switch}                     # fixed: null = adaptive; a number holds alpha

connections:
  - {from: acc_s.m, to: kf.m1}
  - {from: acc_us.m, to: kf.m2}
  - {from: pot.m, to: kf.m3}
  - {from: kf.zs, to: y.zs}
  - {from: kf.zus, to: y.zus}
  - {from: alpha_sw.y, to: y.alpha}
  - {from: ref.y, to: td.v0}
  - {from: y.y, to: eso.y}
  - {from: drs.u, to: eso.u}
  - {from: td.v1, to: nlsef.v1}
  - {from: td.v2, to: nlsef.v2}
  - {from: eso.z1, to: nlsef.z1}
  - {from: eso.z2, to: nlsef.z2}
  - {from: nlsef.u0, to: drs.u0}
  - {from: eso.z3, to: drs.z3}
  - {from: eso.z3, to: lpf.u}
  - {from: eso.z3_dot, to: mit.Tf}          # departure: the rate z3' drives the MIT rule,
  - {from: eso.z3_dot, to: mit.Tf_dot}      # alpha_dot = rho |z3'| (T_{K,w} is left unread)
  - {from: mit.alpha_dot, to: env.u}
  - {from: env.y, to: sat.u}
  - {from: sat.y, to: alpha_sw.u}
