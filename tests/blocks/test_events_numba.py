"""The event blocks compiled by numba: one diagram (one compilation, ~10 s cold, ~1 s cached).

A bouncing ball with a rest speed, a relay with exact switching on a sine, and a quarter car
with tyre contact and bump stops on a high bump run under both backends: the numba run equals
the Python run, and its events match the same independent answers as tests/blocks/test_events.py
and tests/blocks/test_contact.py (the closed forms, the event-driven solve_ivp). The hydraulic
car's contact variants are compiled by tests/test_block_contract.py's backend groups (its
compilation alone costs ~15 s more).
"""

from __future__ import annotations

import numpy as np
import pytest

from runner.api import simulate

from .contact_reference import Bump, Car, intervals, reference
from .test_events import impact_times, sine_switches

BUMP = Bump(t1=0.5, T=0.2, h=0.1)
DIAGRAM = {
    "name": "event_blocks",
    "sim": {"t_end": 2.0, "dt": 1e-3, "solver": "dopri5"},
    "blocks": {
        "road": {
            "type": "bump_road",
            "params": {"bumps": [{"t1": BUMP.t1, "duration": BUMP.T, "h": BUMP.h}]},
        },
        "zero": {"type": "constant", "params": {"value": 0.0}},
        "car": {
            "type": "quarter_car",
            "params": {"tyre_contact": True, "bump_stops": True, "travel_limit": 0.05},
        },
        "ball": {"type": "bouncing_ball", "params": {"e": 0.8, "h0": 1.0, "v_rest": 0.2}},
        "sine": {"type": "sine", "params": {"amplitude": 1.0, "frequency_hz": 1.0}},
        "relay": {"type": "relay", "params": {"switch_on": 0.5, "switch_off": -0.25, "exact": True}},
    },
    "connections": [
        {"from": "road.zr", "to": "car.zr"},
        {"from": "zero.y", "to": "car.u"},
        {"from": "sine.y", "to": "relay.u"},
    ],
}


@pytest.fixture(scope="module")
def runs():
    return simulate(DIAGRAM, backend="python"), simulate(DIAGRAM, backend="numba")


def test_numba_gives_the_python_numbers(runs):
    py, nb = runs
    assert py.status == nb.status == "ok", (py.message, nb.message)
    assert nb.meta["backend"] == "numba" and nb.meta["solver_stats"] == py.meta["solver_stats"]
    for name, a in py.signals.items():
        scale = float(np.max(np.abs(a))) or 1.0
        assert float(np.max(np.abs(nb[name] - a))) <= 1e-12 * scale, name


def test_numba_events_match_the_independent_answers(runs):
    _, nb = runs
    t = nb.t
    # ball: the closed-form impacts before t = 2 s (three)
    want = impact_times(0.8, 10)
    want = want[want <= 2.0]
    b = nb["ball.bounces"][:, 0]
    new = np.flatnonzero(np.diff(b) > 0) + 1
    assert len(new) == len(want) == 3 and np.max(np.abs(nb["ball.t_impact"][new, 0] - want)) < 1e-9
    # relay: where the sine crosses its switching points
    s = nb["relay.switches"][:, 0]
    new = np.flatnonzero(np.diff(s) > 0) + 1
    assert np.max(np.abs(nb["relay.t_switch"][new, 0] - sine_switches(0.5, -0.25, 2.0))) < 1e-9
    # car: every lift-off, landing and stop time against the event-driven solve_ivp
    ref = reference(Car(contact=True, stops=True, L=0.05), BUMP, 2.0)
    air = intervals(t, nb["car.time_airborne"][:, 0], nb["car.airborne"][:, 0])
    stops = intervals(t, nb["car.time_on_stops"][:, 0], np.abs(nb["car.stop"][:, 0]))
    assert np.max(np.abs(np.ravel(air) - ref.times("lift", "land"))) < 1e-6
    want = ref.times("ext", "comp", "ext_release", "comp_release")
    assert np.max(np.abs(np.ravel(stops) - want)) < 1e-6
    assert nb["car.stop_hits"][-1, 0] == len(ref.times("ext", "comp")) == 3
