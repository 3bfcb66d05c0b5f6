"""quarter_car / hydraulic_quarter_car with tyre_contact and bump_stops (events).

Every lift-off, landing, stop engagement and release is checked against an event-driven
``scipy.integrate.solve_ivp`` of the same physics written in tests/blocks/contact_reference.py
(DOP853, rtol 1e-12, terminal events and restarts), to 1e-6 s. The times are read from the
car's exact time integrals (``time_airborne``, ``time_on_stops``) and modes on the record grid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runner.api import load, simulate
from runner.errors import DiagramError

from .contact_reference import Bump, Car, intervals, reference

EXAMPLES = Path(__file__).resolve().parents[2] / "diagrams" / "examples"
T_EVENT = 1e-6  # s: the located event times against the reference


def car_diagram(car_params, bump, solver="dopri5", dt=1e-3, t_end=2.0, car_type="quarter_car", sweep=None):
    """A passive car (u = 0) on one bump of ``bump`` (a contact_reference.Bump)."""
    d = {
        "name": "contact",
        "sim": {"t_end": t_end, "dt": dt, "solver": solver},
        "blocks": {
            "road": {
                "type": "bump_road",
                "params": {"bumps": [{"t1": bump.t1, "duration": bump.T, "h": bump.h}]},
            },
            "zero": {"type": "constant", "params": {"value": 0.0}},
            "car": {"type": car_type, "params": dict(car_params)},
        },
        "connections": [{"from": "road.zr", "to": "car.zr"}, {"from": "zero.y", "to": "car.u"}],
    }
    if sweep:
        d["sweep"] = sweep
    return d


def flights(res, col=0):
    return intervals(res.t, res["car.time_airborne"][:, col], res["car.airborne"][:, col])


def stop_spans(res, col=0):
    return intervals(res.t, res["car.time_on_stops"][:, col], np.abs(res["car.stop"][:, col]))


def flat(spans):
    return np.array([t for span in spans for t in span])


THROW = Bump(t1=0.5, T=2.0 / 15.0, h=0.08)  # 2 m at 15 m/s, 8 cm: the wheel leaves the road three times


@pytest.mark.parametrize("solver", ["dopri5", "rk4"])
def test_lift_off_and_landing_times_match_an_event_driven_solve_ivp(solver):
    ref = reference(Car(contact=True), THROW, 2.0)
    res = simulate(car_diagram({"tyre_contact": True}, THROW, solver=solver), backend="python")
    assert res.status == "ok", res.message
    want = np.array(ref.times("lift", "land"))
    assert len(want) == 6  # three flights: the test's premise
    got = flat(flights(res))
    assert got.shape == want.shape and np.max(np.abs(got - want)) < T_EVENT
    assert res["car.lift_offs"][-1, 0] == 3.0 and res["car.airborne"][-1, 0] == 0.0
    # the share of time off the road, from the reference's own event times
    air = sum(b - a for a, b in zip(want[::2], want[1::2]))
    assert abs(res["car.time_airborne"][-1, 0] - air) < 2 * T_EVENT
    # while airborne the road carries nothing; on the road it pushes (never pulls)
    on = res["car.airborne"][:, 0] < 0.5
    assert np.all(res["car.contact_force"][~on, 0] == 0.0) and np.all(res["car.contact_force"][on, 0] > -1e-6)
    if solver == "dopri5":  # the states on the record grid, within the solver's rtol (1e-6)
        y = ref.states(res.t)
        for j, name in enumerate(("zs", "zs_dot", "zus", "zus_dot")):
            scale = np.max(np.abs(y[j]))
            assert np.max(np.abs(res[f"car.{name}"][:, 0] - y[j])) < 1e-6 * scale, name


@pytest.mark.parametrize("contact", [True, False], ids=["with_contact", "stops_only"])
def test_bump_stop_hits_and_times_match_an_event_driven_solve_ivp(contact):
    bump = Bump(t1=0.5, T=0.2, h=0.1)
    car = Car(contact=contact, stops=True, L=0.05, k_stop=1e5, c_stop=1e3)
    ref = reference(car, bump, 2.0)
    params = {"tyre_contact": contact, "bump_stops": True, "travel_limit": 0.05, "k_stop": 1e5, "c_stop": 1e3}
    res = simulate(car_diagram(params, bump), backend="python")
    assert res.status == "ok", res.message  # the travel limit no longer stops the run
    assert np.max(np.abs(res["car.deflection"][:, 0])) > 0.05  # the stops were reached
    hits = ref.times("ext", "comp")
    assert len(hits) == 3 and res["car.stop_hits"][-1, 0] == len(hits)
    want = np.array(ref.times("ext", "comp", "ext_release", "comp_release"))
    got = flat(stop_spans(res))
    assert got.shape == want.shape and np.max(np.abs(got - want)) < T_EVENT
    # which stop: +1 while extended past the limit, -1 while compressed past it
    for (a, b), name in zip(stop_spans(res), [n for n, _ in ref.events if n in ("ext", "comp")]):
        inside = (res.t > a) & (res.t < b)
        assert np.all(res["car.stop"][inside, 0] == (1.0 if name == "ext" else -1.0))
    if contact:
        lifts = np.array(ref.times("lift", "land"))
        assert len(lifts) == 4 and np.max(np.abs(flat(flights(res)) - lifts)) < T_EVENT
    else:
        assert res["car.lift_offs"][-1, 0] == 0.0 and res["car.time_airborne"][-1, 0] == 0.0


def test_the_wheel_hop_example_matches_the_reference():
    """diagrams/examples/wheel_hop.yaml: 2 lift-offs and 3 stop hits, every time to 1e-6 s."""
    system = load(EXAMPLES / "wheel_hop.yaml")
    p = system.block_params["car"][0]
    rp = system.block_params["road"][0]
    bump = Bump(t1=rp.bumps[0].t1, T=rp.bumps[0].length / rp.v, h=rp.bumps[0].h)
    car = Car(contact=True, stops=True, L=p.travel_limit, k_stop=p.k_stop, c_stop=p.c_stop)
    ref = reference(car, bump, system.sim.t_end)
    res = simulate(system, backend="python")
    assert res.status == "ok", res.message
    assert len(ref.times("lift")) == 2 and len(ref.times("ext", "comp")) == 3  # what the header says
    assert res["car.lift_offs"][-1, 0] == 2.0 and res["car.stop_hits"][-1, 0] == 3.0
    assert np.max(np.abs(flat(flights(res)) - ref.times("lift", "land"))) < T_EVENT
    want = ref.times("ext", "comp", "ext_release", "comp_release")
    assert np.max(np.abs(flat(stop_spans(res)) - want)) < T_EVENT


def test_the_hydraulic_car_without_actuator_lifts_off_as_the_reference():
    """hydraulic_quarter_car with Ap = 0 is the passive car: the same shared contact code."""
    ref = reference(Car(contact=True), THROW, 2.0)
    params = {"tyre_contact": True, "Ap": 0.0}
    res = simulate(car_diagram(params, THROW, car_type="hydraulic_quarter_car"), backend="python")
    assert res.status == "ok", res.message
    assert np.max(np.abs(flat(flights(res)) - ref.times("lift", "land"))) < T_EVENT


def test_a_sweep_gives_each_variant_its_single_run():
    """Three stop stiffnesses in one sweep (one batch: each scenario its own float loop)."""
    bump = Bump(t1=0.5, T=0.2, h=0.1)
    base = {"tyre_contact": True, "bump_stops": True, "travel_limit": 0.05}
    ks = [5e4, 1e5, 2e5]
    sweep = {"mode": "grid", "params": {"car.k_stop": ks}}
    swept = simulate(car_diagram(base, bump, sweep=sweep), backend="python")
    assert swept.status == "ok", swept.message
    hits = []
    for i, k in enumerate(ks):
        single = simulate(car_diagram({**base, "k_stop": k}, bump), backend="python")
        for name in ("zs", "zus", "stop_hits", "lift_offs", "time_airborne", "time_on_stops"):
            np.testing.assert_array_equal(
                swept[f"car.{name}"][:, i], single[f"car.{name}"][:, 0], err_msg=name
            )
        hits.append(single["car.stop_hits"][-1, 0])
        ref = reference(Car(contact=True, stops=True, L=0.05, k_stop=k), bump, 2.0)
        assert hits[-1] == len(ref.times("ext", "comp"))
    assert len(set(swept["car.time_on_stops"][-1])) == 3  # the variants differ


def test_the_defaults_keep_the_car_and_its_travel_limit():
    """Off by default: the old ports and states, and the travel limit still stops the run."""
    default = load(car_diagram({}, THROW)).blocks["car"]
    assert default.states == ("zs", "zs_dot", "zus", "zus_dot") and not default.discrete_states
    assert not default.events and len(default.outputs) == 9
    bump = Bump(t1=0.5, T=0.2, h=0.1)
    stopped = simulate(car_diagram({"travel_limit": 0.05}, bump), backend="python")
    assert stopped.status == "limit" and "car.deflection" in stopped.message
    through = simulate(car_diagram({"travel_limit": 0.05, "bump_stops": True}, bump), backend="python")
    assert through.status == "ok" and through.t[-1] == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("params", "words"),
    [
        (
            {"tyre_contact": True, "Cus": 100.0, "zr_dot_input": True},
            "tyre_contact models the tyre as a spring",
        ),
        ({"bump_stops": True, "travel_limit": float("inf")}, "give a finite travel_limit"),
        ({"bump_stops": True, "k_stop": -1.0}, "k_stop"),
    ],
)
def test_bad_contact_parameters_are_refused(params, words):
    with pytest.raises(DiagramError, match=words):
        load(car_diagram(params, THROW))
