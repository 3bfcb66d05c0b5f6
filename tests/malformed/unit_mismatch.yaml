# problem: the body displacement car.zs [m] drives an accelerometer input [m/s^2]
# path: connections[2]
# expect: unit mismatch
# expect: car.zs is in m
# expect: acc.a expects m/s^2
name: unit_mismatch
sim: {t_end: 0.1, dt: 0.01}
blocks:
  road: {type: constant}
  force: {type: constant}
  car: {type: quarter_car}
  acc: {type: accelerometer}
connections:
  - {from: road.y, to: car.zr}
  - {from: force.y, to: car.u}
  - {from: car.zs, to: acc.a}
