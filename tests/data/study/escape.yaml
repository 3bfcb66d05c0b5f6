# A test diagram for studies whose controlled car diverges on some seeds only: x' = x^2 - 1 + w
# (w white noise from an accelerometer on a zero signal) rests near x = -1 until the noise pushes
# it over x = +1; then x blows up in finite time and the car it drives with it. The passive car
# and the controlled car ride the same ISO road. The gain k sets how hard x drives the car.
name: escape
sim: {t_end: 1.0, dt: 0.001, solver: rk4, seed: 1}
blocks:
  iso:     {type: iso8608_road, params: {Gq: 5.12e-4, v: 15.0}}
  zero:    {type: constant, params: {value: 0.0}}
  one:     {type: constant, params: {value: 1.0}}
  noise:   {type: accelerometer, params: {std: 120.0}}
  sq:      {type: product}
  rhs:     {type: sum, params: {signs: "+-+"}}
  x:       {type: integrator, params: {x0: -1.0}}
  k:       {type: gain, params: {k: 10.0}}
  car:     {type: quarter_car}
  passive: {type: quarter_car}
  u0:      {type: constant, params: {value: 0.0}}
connections:
  - {from: zero.y, to: noise.a}
  - {from: x.y, to: sq.u1}
  - {from: x.y, to: sq.u2}
  - {from: sq.y, to: rhs.u1}
  - {from: one.y, to: rhs.u2}
  - {from: noise.m, to: rhs.u3}
  - {from: rhs.y, to: x.u}
  - {from: x.y, to: k.u}
  - {from: k.y, to: car.u}
  - {from: iso.zr, to: car.zr}
  - {from: iso.zr, to: passive.zr}
  - {from: u0.y, to: passive.u}
metrics: {baseline: passive, cars: [car]}
