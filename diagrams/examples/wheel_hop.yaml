# yaml-language-server: $schema=../schema/diagram.schema.json
# A passive quarter car over a short, high bump: the wheel leaves the road and the suspension
# hits its bump stops (quarter_car with tyre_contact and bump_stops: events, modes, counters).
#
#   road      one (1 - cos) bump, 0.1 m high and 3 m long at 15 m/s (0.2 s), from t = 0.5 s
#   car       the paper's quarter car; tyre force (ms + mus) g - Kus (zus - zr) >= 0 or the wheel
#             flies (until it touches the road again); stops of 1e5 N/m and 1e3 N s/m beyond
#             +-0.05 m of suspension travel (the run goes on through them)
#
# The car's outputs count what happened: lift_offs and stop_hits, time_airborne and
# time_on_stops (continuous states whose derivatives are the modes, so the time off the road is
# exact), airborne and stop (the modes). On this bump the compression stop engages, the wheel
# lifts off twice, the extension stop engages once as the wheel drops, the compression stop once
# more on the rebound: 2 lift-offs, 3 stop hits. tests/blocks/test_contact.py checks every
# lift-off, landing, engagement and release time against an event-driven scipy solve_ivp of the
# same equations (rtol 1e-12) to 1e-6 s (rk4 at 1 ms gets within 2e-8 s; --set sim.solver=dopri5
# within 3e-9 s).
#
#   blockrun diagrams/examples/wheel_hop.yaml
#   blockrun draw diagrams/examples/wheel_hop.yaml -o diagrams/examples/wheel_hop.svg
name: wheel_hop
description: a quarter car over a high bump lifts its wheel off the road and hits its bump stops
sim: {t_end: 2.0, dt: 0.001, solver: rk4}

blocks:
  road:    {type: bump_road, params: {bumps: [{t1: 0.5, length: 3.0, h: 0.1}], v: 15.0}}
  passive: {type: constant, params: {value: 0.0}}
  car:
    type: quarter_car
    params: {tyre_contact: true, bump_stops: true, travel_limit: 0.05, k_stop: 100000.0, c_stop: 1000.0}

connections:
  - {from: road.zr, to: car.zr}
  - {from: passive.y, to: car.u}

views:
  - {name: heights, signals: [road.zr, car.zs, car.zus]}
  - {name: forces, signals: [car.contact_force, car.stop_force]}
  - {name: deflection, signals: [car.deflection]}
  - {name: counters, signals: [car.airborne, car.lift_offs, car.stop, car.stop_hits]}
