name: pd_mass
sim: {t_end: 3.0, dt: 0.001}
blocks:
  v: {type: integrator, params: {x0: 0.0}}
  x: {type: integrator, params: {x0: 1.0}}
  ctrl: {type: subsystem, file: subsystems/pd.yaml, params: {kd.k: 2.0}}
connections:
  - {from: ctrl.u, to: v.u}
  - {from: v.y, to: x.u}
  - {from: x.y, to: ctrl.x}
  - {from: v.y, to: ctrl.v}
